"""``embody robot NAME|PATH [--json]``: print a robot description after checking it against its MJCF."""

from __future__ import annotations

import argparse
import json
import math


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("robot", help="check and print a robot description (YAML + MJCF)")
    p.add_argument("robot", metavar="NAME|PATH", help="shipped robot name (op3, poppy_torso) or a YAML path")
    p.add_argument("--json", action="store_true", help="print the resolved description as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from embody.robot import load_robot

    spec = load_robot(args.robot)
    if args.json:
        print(json.dumps(spec.to_dict(), indent=2))
        return 0
    print(f"robot   {spec.name}  ({spec.path})")
    print(f"mjcf    {spec.mjcf}")
    print(f"base    {spec.base}   rate {spec.rate_hz:g} Hz")
    print(f"bus     {spec.bus.port}  {spec.bus.baudrate} baud  Protocol {spec.bus.protocol:.1f}")
    print(f"{'joint':<14} {'id':>3} {'model':<11} {'dir':>3} {'lower rad':>9} {'upper rad':>9} "
          f"{'vmax rad/s':>10} {'amax rad/s2':>11} {'rest rad':>8}")
    for j in spec.joints:
        print(f"{j.name:<14} {j.servo_id:>3} {j.model:<11} {j.direction:>+3d} "
              f"{j.lower:>9.3f} {j.upper:>9.3f} {j.max_velocity:>10.2f} "
              f"{j.max_acceleration:>11.1f} {j.rest:>8.3f}")
    if spec.standing_pose:
        held = ", ".join(f"{k} {math.degrees(v):g}" for k, v in spec.standing_pose.items())
        print(f"standing pose (deg): {held}")
    return 0
