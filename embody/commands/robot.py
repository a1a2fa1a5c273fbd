"""``embody robot NAME|PATH [--json]``: print a robot description after checking it against its MJCF."""

from __future__ import annotations

import argparse
import json
import math


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("robot", help="check and print a robot description (YAML + MJCF)")
    from embody.robot import robot_help

    p.add_argument("robot", metavar="NAME|PATH", help=robot_help())
    p.add_argument("--json", action="store_true", help="print the resolved description as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from embody.robot import load_robot

    spec = load_robot(args.robot)
    if spec.retarget:  # the retarget section is retarget/'s: checked by its parser, naming the key path
        from retarget.mapping import parse_mapping

        parse_mapping(spec.retarget, spec.path.name, spec.joint_names)
    if args.json:
        print(json.dumps(spec.to_dict(), indent=2))
        return 0
    print(f"robot   {spec.name}  ({spec.path})")
    print(f"mjcf    {spec.mjcf}")
    print(f"base    {spec.base}   rate {spec.rate_hz:g} Hz")
    print(f"bus     {spec.bus.port}  {spec.bus.baudrate} baud  Protocol {spec.bus.protocol:.1f}")
    print(f"{'joint':<22} {'id':>3} {'model':<12} {'gear':>7} {'lower rad':>9} {'upper rad':>9} "
          f"{'vmax rad/s':>10} {'amax rad/s2':>11} {'rest rad':>8}  gains")
    for j in spec.joints:
        gear = "coupled" if j.coupled else f"{j.gear_ratio:+.3f}"
        gains = "factory" if j.gains is None else f"{j.gains.p}/{j.gains.i}/{j.gains.d}"
        mode = "  multi-turn" if j.mode == "extended_position" else ""
        print(f"{j.name:<22} {j.servo_id:>3} {j.model:<12} {gear:>7} "
              f"{j.lower:>9.3f} {j.upper:>9.3f} {j.max_velocity:>10.2f} "
              f"{j.max_acceleration:>11.1f} {j.rest:>8.3f}  {gains}{mode}")
    for c in spec.couplings:
        rows = "; ".join(" ".join(f"{x:+.4g}" for x in r) for r in c.servo_from_joint)
        print(f"coupling {', '.join(c.joints)}: servo angles = [{rows}] x joint angles")
    if spec.standing_pose:
        held = ", ".join(f"{k} {math.degrees(v):g}" for k, v in spec.standing_pose.items())
        print(f"standing pose (deg): {held}")
    return 0
