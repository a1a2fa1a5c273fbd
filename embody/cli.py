"""The ``embody`` command line: discovers the command modules and maps errors to exit codes.

Exit codes: 0 success, 1 a check failed or a run was aborted safely, 2 bad input or usage (one
``error: ...`` line on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import importlib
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


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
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
