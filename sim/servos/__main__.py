"""``python -m sim.servos``: the simulated bus in its own process (same options as ``embody sim-servos``)."""

from __future__ import annotations

import argparse
import sys

from embody.errors import EmbodyError
from sim.servos.runner import add_arguments, serve


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sim.servos", description=__doc__)
    add_arguments(p)
    args = p.parse_args(argv)
    try:
        return serve(args)
    except EmbodyError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return exc.exit_code
    except (FileNotFoundError, PermissionError) as exc:
        sys.stderr.write(f"error: {exc.filename}: {exc.strerror}\n")
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
