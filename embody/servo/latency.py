"""USB-serial latency timer: read it from sysfs so the SDK's reply timeout matches the adapter.

FTDI-based adapters (U2D2, USB2Dynamixel) hold short replies for up to ``latency_timer`` ms (16 by
default) before sending them up the USB. The SDK's packet timeout is ``wire + 2 * LATENCY_TIMER + 2`` ms;
if LATENCY_TIMER is smaller than the adapter's value, replies time out; if it is larger, a missing servo
costs a whole 30 Hz frame. So we read the adapter's value, use it, and warn when it is the 16 ms default.
A pseudo-terminal (the emulator) has no latency timer: we skip the lookup and use a small fixed value.

Set-up transfers (ping, register read/write: not on the 30 Hz clock) on a pty also get a reply floor,
``PTY_SETUP_REPLY_MS``: the emulator is an ordinary process on the same CPUs, so its answer comes when
the kernel runs it, not after a wire time. Waiting longer costs nothing when it answers (the wait ends
at the first byte); only an absent servo costs the floor, once per try. A real adapter keeps the SDK's
formula: a servo answers within its return delay, and the adapter's latency timer is in the formula.
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path

SYSFS_USB_SERIAL = Path("/sys/bus/usb-serial/devices")
FTDI_DEFAULT_MS = 16
#: Latency used on a pty: no USB frames, but the emulator is another process on a shared CPU.
PTY_LATENCY_MS = 5.0
#: The least a set-up transfer waits for its reply on a pty. Ping round trips to the emulator process
#: on this project's 2-core VM with both cores busy: p50 0.9 ms, p99 17 ms, p99.9 110 ms (one try in a
#: thousand); the retries (after draining a late reply, see DynamixelBus) cover that tail.
PTY_SETUP_REPLY_MS = 100.0

UDEV_RULE = 'ACTION=="add", SUBSYSTEM=="usb-serial", DRIVER=="ftdi_sio", ATTR{latency_timer}="1"'


def udev_hint(dev: str) -> str:
    return (
        f"set it to 1 ms: echo 1 | sudo tee /sys/bus/usb-serial/devices/{dev}/latency_timer, or for good "
        f"with a udev rule in /etc/udev/rules.d/99-dynamixel.rules: {UDEV_RULE} (see docs/hardware.md)"
    )


@dataclass(frozen=True)
class Latency:
    """The latency the SDK should assume for a port, where it came from, and a warning if any."""

    ms: float
    source: str  # "sysfs", "pty", "default", "override"
    warning: str | None = None
    setup_reply_ms: float = 0.0  # least wait for a set-up transfer's reply (pty); 0 = the SDK's formula


def is_pty(device: str) -> bool:
    """True for a pseudo-terminal slave (/dev/pts/N): the emulator's port."""
    try:
        real = os.path.realpath(device)
        st = os.stat(real)
    except OSError:
        return False
    # Unix98 pty slaves have major numbers 136..143 on Linux.
    return stat.S_ISCHR(st.st_mode) and (real.startswith("/dev/pts/") or 136 <= os.major(st.st_rdev) <= 143)


def sysfs_latency_path(device: str, root: Path = SYSFS_USB_SERIAL) -> Path | None:
    """``/sys/bus/usb-serial/devices/ttyUSB0/latency_timer`` for ``/dev/ttyUSB0`` or a by-id link to it."""
    name = os.path.basename(os.path.realpath(device))
    path = root / name / "latency_timer"
    return path if path.exists() else None


def detect_latency(device: str, override_ms: float | None = None, root: Path = SYSFS_USB_SERIAL) -> Latency:
    """Latency for ``device``: an explicit override, the adapter's sysfs value, or the FTDI default.

    Never raises: a pty or an adapter without the attribute just gets a sensible value and, for a
    real adapter whose timer cannot be read, a warning.
    """
    pty = is_pty(device)
    if override_ms is not None:
        return Latency(float(override_ms), "override", setup_reply_ms=PTY_SETUP_REPLY_MS if pty else 0.0)
    if pty:
        return Latency(PTY_LATENCY_MS, "pty", setup_reply_ms=PTY_SETUP_REPLY_MS)
    path = sysfs_latency_path(device, root)
    if path is None:
        return Latency(
            float(FTDI_DEFAULT_MS),
            "default",
            f"{device}: no sysfs latency_timer found; assuming the FTDI default {FTDI_DEFAULT_MS} ms "
            "(replies may take a whole frame)",
        )
    try:
        value = int(path.read_text().strip())
    except (OSError, ValueError) as exc:
        return Latency(float(FTDI_DEFAULT_MS), "default", f"{path}: unreadable ({exc}); assuming 16 ms")
    warning = None
    if value >= FTDI_DEFAULT_MS:
        warning = f"{device}: USB latency timer is {value} ms; " + udev_hint(path.parent.name)
    return Latency(float(value), "sysfs", warning)
