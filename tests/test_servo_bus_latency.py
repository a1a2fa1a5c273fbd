"""Latency timer lookup (sysfs, pty, missing) and the select-waiting PortHandler."""

from __future__ import annotations

import os
import threading
import time
import tty

from embody.servo.latency import FTDI_DEFAULT_MS, PTY_LATENCY_MS, detect_latency, is_pty, sysfs_latency_path
from embody.servo.port import PolledPortHandler


def _fake_sysfs(tmp_path, name, value):
    d = tmp_path / name
    d.mkdir()
    (d / "latency_timer").write_text(f"{value}\n")
    return tmp_path


def test_sysfs_16ms_warns_with_the_udev_rule(tmp_path):
    root = _fake_sysfs(tmp_path, "ttyUSB0", 16)
    lat = detect_latency("/dev/ttyUSB0", root=root)
    assert lat.ms == 16 and lat.source == "sysfs"
    assert "latency_timer" in lat.warning and 'ATTR{latency_timer}="1"' in lat.warning


def test_sysfs_1ms_is_used_without_warning(tmp_path):
    root = _fake_sysfs(tmp_path, "ttyUSB1", 1)
    assert sysfs_latency_path("/dev/ttyUSB1", root) == root / "ttyUSB1" / "latency_timer"
    lat = detect_latency("/dev/ttyUSB1", root=root)
    assert lat.ms == 1 and lat.warning is None


def test_unknown_adapter_assumes_ftdi_default_and_says_so(tmp_path):
    lat = detect_latency("/dev/ttyACM7", root=tmp_path)
    assert lat.ms == FTDI_DEFAULT_MS and lat.source == "default" and "no sysfs latency_timer" in lat.warning


def test_pty_is_skipped_and_override_wins():
    master, slave = os.openpty()
    try:
        name = os.ttyname(slave)
        assert is_pty(name)
        lat = detect_latency(name)
        assert lat.source == "pty" and lat.ms == PTY_LATENCY_MS and lat.warning is None
        assert detect_latency(name, override_ms=4).ms == 4
    finally:
        os.close(master)
        os.close(slave)
    assert not is_pty("/dev/null")


def test_read_waits_in_select_not_a_spin():
    """A read with nothing pending sleeps until the SDK's packet deadline, using ~no CPU."""
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        port = PolledPortHandler(os.ttyname(slave), latency_ms=50)
        assert port.setBaudRate(1_000_000)
        port.setPacketTimeout(0)  # 2 * 50 + 2 ms
        c0, w0 = time.process_time(), time.monotonic()
        while not port.isPacketTimeout():
            assert port.readPort(10) == b""
        cpu, wall = time.process_time() - c0, time.monotonic() - w0
        assert wall >= 0.09
        assert cpu < 0.5 * wall  # a spin would burn ~all of it
        # Bytes arriving mid-wait wake the read at once.
        port.setPacketTimeout(0)
        threading.Timer(0.02, os.write, (master, b"\xff\xff")).start()
        got = b""
        while len(got) < 2 and not port.isPacketTimeout():
            got += port.readPort(2)
        assert got == b"\xff\xff"
        port.closePort()
    finally:
        os.close(master)
        os.close(slave)
