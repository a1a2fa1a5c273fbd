"""``embody sim-servos``: simulated Dynamixel servos on a pseudo-terminal (first stdout line: the port)."""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sim-servos", help="simulate a robot's Dynamixel bus on a pty (prints the port, serves until Ctrl-C)",
        description="Serve simulated Dynamixel servos behind a pseudo-terminal that dynamixel-sdk opens like "
                    "a USB adapter. The first stdout line is the device path.",
    )
    from sim.servos.runner import add_arguments

    add_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sim.servos.runner import serve

    return serve(args)
