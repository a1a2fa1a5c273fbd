"""The ``embody`` command line: discovers the command modules and maps errors to exit codes.

Exit codes: 0 success, 1 a check failed or a run was aborted safely, 2 bad input or usage (one
``error: ...`` line on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import functools
import importlib
import os
import pkgutil
import sys
from collections.abc import Sequence

from embody import __version__, commands
from embody.errors import EmbodyError


class _Parser(argparse.ArgumentParser):
    """argparse exits 2 on usage errors already; make its message one ``error:`` line like ours."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"error: {self.prog}: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="embody",
        description="Make humanoid robots and avatars gesture while they speak.",
    )
    parser.add_argument("--version", action="version", version=f"embody {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(sub)
    # Keep `embody --help` in alphabetical order whatever the discovery order.
    sub._choices_actions.sort(key=lambda a: a.dest)  # noqa: SLF001
    return parser


@functools.lru_cache(maxsize=4)
def _parser(robots_help: str) -> argparse.ArgumentParser:
    """``build_parser()`` once per process: a process that runs several commands (the test suite, a
    script calling :func:`main`) built its ~250 arguments again for each (~20 ms, mostly argparse's
    formatter and gettext look-ups), and ``parse_args`` leaves a parser as it found it. The one thing a
    parser takes from outside is the robots named in ``--robot``'s help (``robot_help()``: the robots
    folder, ``EMBODY_ROBOTS_DIR``), so that is the key."""
    return build_parser()


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; a reader that closes stdout early (``embody robot op3 --json | head``) ends it
    quietly with exit 1, as the Python docs advise, instead of a BrokenPipeError traceback."""
    try:
        code = _main(argv)
        sys.stdout.flush()  # inside the try: the last buffered output can meet the closed pipe too
        return code
    except BrokenPipeError:
        if not _stdout_closed():
            raise  # another pipe (a child process's): not ours to hide
        # Python flushes stdout again at exit: point it at /dev/null so that flush cannot fail.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1


def _stdout_closed() -> bool:
    """Whether stdout is a pipe nobody reads any more (poll reports an error on its write end)."""
    import select

    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        return any(ev & (select.POLLERR | select.POLLHUP) for _fd, ev in poller.poll(0))
    except (OSError, ValueError, AttributeError):  # no fileno (captured), or no poll on this platform
        return False


def _main(argv: Sequence[str] | None) -> int:
    from embody.robot import robot_help

    parser = _parser(robot_help())
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except EmbodyError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return exc.exit_code
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        name = exc.filename if exc.filename is not None else ""
        sys.stderr.write(f"error: {name}: {exc.strerror or exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("error: interrupted\n")
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
