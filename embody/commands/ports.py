"""``embody ports``: the serial adapters present, and whether this user may open them.

One line per adapter (pyserial's ``list_ports``, plus any device named on the command line, e.g. the
emulator's pty): device, USB vendor:product id and description, the FTDI latency timer (1 ms wanted),
and access: the dialout-group or udev hint when the user may not open it. ``--plug`` (LeRobot's
find-port) lists the adapters, asks you to unplug (or plug in) yours, lists them again and names the
one that went away or appeared.
"""

from __future__ import annotations

import argparse
import grp
import os
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("ports", help="list serial adapters (latency timer, access); find yours")
    p.add_argument("devices", nargs="*", help="also describe these devices (e.g. the emulator's pty)")
    p.add_argument("--plug", action="store_true",
                   help="find the adapter: unplug or plug it in when asked, and press Enter")
    p.set_defaults(func=run)


def _comports() -> dict[str, object]:
    from serial.tools import list_ports

    return {p.device: p for p in list_ports.comports()}


def _latency(device: str) -> str:
    from embody.servo.latency import FTDI_DEFAULT_MS, is_pty, sysfs_latency_path

    if is_pty(device):
        return "pty (none)"
    path = sysfs_latency_path(device)
    if path is None:
        return "-"
    try:
        ms = int(path.read_text().strip())
    except (OSError, ValueError):
        return "unreadable"
    return f"{ms} ms" + (" (set it to 1: docs/hardware.md)" if ms >= FTDI_DEFAULT_MS else "")


def access(device: str) -> str:
    """'ok', or why this user cannot open the device and what to do about it."""
    if not os.path.exists(device):
        return "absent"
    if os.access(device, os.R_OK | os.W_OK):
        return "ok"
    try:
        group = grp.getgrgid(os.stat(device).st_gid).gr_name
    except (KeyError, OSError):
        group = "dialout"
    return (f"no permission: sudo usermod -aG {group} $USER and log in again (or a udev rule with "
            f'MODE="0666", docs/hardware.md)')


def describe(device: str, info=None) -> tuple[str, str, str, str, str]:
    usb = "-"
    text = "-"
    if info is not None:
        if getattr(info, "vid", None) is not None:
            usb = f"{info.vid:04x}:{info.pid:04x}"
        text = info.description or "-"
        if getattr(info, "serial_number", None):
            text += f" (serial {info.serial_number})"
    return device, usb, text, _latency(device), access(device)


def table(rows) -> str:
    from embody.commands.scan import _format

    return _format([("device", "usb id", "description", "latency timer", "access"), *rows])


def run(args: argparse.Namespace) -> int:
    from embody.errors import UsageError

    ports = _comports()
    rows = [describe(d, info) for d, info in sorted(ports.items())]
    rows += [describe(d) for d in args.devices if d not in ports]
    if not args.plug:
        print(table(rows) if rows else "no serial adapter found: plug in the U2D2 / USB2Dynamixel / OpenCR")
        return 0 if rows else 1
    if not sys.stdin.isatty():
        raise UsageError("--plug asks you to unplug the adapter: run it in a terminal")
    before = set(ports)
    print(table(rows) if rows else "no serial adapter now")
    input("unplug the adapter (or plug it in, if it is out), then press Enter ")
    after = _comports()
    gone, came = sorted(before - set(after)), sorted(set(after) - before)
    if len(gone) + len(came) != 1:
        print(f"no single change (gone: {', '.join(gone) or 'none'}; appeared: {', '.join(came) or 'none'}); "
              "wait a second after plugging and try again")
        return 1
    if gone:
        print(f"your adapter is {gone[0]}: plug it back in (use it as --port {gone[0]})")
    else:
        print(table([describe(came[0], after[came[0]])]))
        print(f"your adapter is {came[0]} (use it as --port {came[0]})")
    return 0
