"""`embody sim-servos`, the separate-process runner, the vanishing port, bad inputs and exit codes."""

from __future__ import annotations

import termios
import time

import dynamixel_sdk as sdk
import dynamixel_sdk.port_handler as port_handler
import pytest
import serial

from embody.cli import main
from sim.servos import SimServosError, SimulatedBus, start_process

OK = sdk.COMM_SUCCESS


@pytest.fixture(autouse=True)
def _short_latency(monkeypatch):
    monkeypatch.setattr(port_handler, "LATENCY_TIMER", 8)


@pytest.mark.parametrize("argv, message", [
    (["--robot", "no_such_robot"], "unknown robot 'no_such_robot'"),
    (["--servos", "1:XM430-W350", "--faults", "silent:1@x"], "fault 'silent:1@x': start must be seconds"),
    (["--servos", "1:XM999"], "servo 1: unknown servo model 'XM999'"),
    (["--servos", "1-3:XM430-W350"], "--servos: expected ID[..ID]:MODEL"),
    (["--servos", "1:AX-12A"], "no Protocol 2.0 control table"),
    (["--servos", "1:XM430-W350", "--registers", "Nope=3"], "has no register 'Nope'"),
    (["--servos", "1:XM430-W350", "--registers", "ID"], "--registers: expected NAME=INT"),
    (["--servos", "1:XM430-W350", "--physics"], "--physics needs --robot"),
    (["--robot", "op3", "--protocol", "1.0"], "contradicts op3.yaml"),
    (["--servos", "1:XM430-W350", "--realtime", "0"], "--realtime priority must be 1..99, got 0"),
])
def test_bad_input_is_one_error_line_and_exit_2(argv, message, capsys):
    assert main(["sim-servos", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and err.count("\n") == 1


@pytest.mark.realtime
def test_realtime_process_serves_and_reports_its_scheduling():
    """--realtime asks for SCHED_FIFO before the server thread starts (scheduling is per thread in Linux
    and inherited): granted where permitted, refused with a line on stderr elsewhere; serves either way."""
    import os

    with start_process(servos="1:XL330-M288", realtime=True) as proc:
        port = sdk.PortHandler(proc.port)
        assert port.openPort()
        ph = sdk.PacketHandler(2.0)
        assert any(ph.ping(port, 1)[:2] == (1200, OK) for _ in range(5))
        port.closePort()
        tasks = os.listdir(f"/proc/{proc.proc.pid}/task")
        fifo = sum(os.sched_getscheduler(int(t)) == os.SCHED_FIFO for t in tasks)
        # main and server threads (library thread pools started at import keep their own policy)
        assert fifo >= 2 if proc.realtime else fifo == 0
        if proc.realtime:
            assert proc.realtime == "SCHED_FIFO priority 49"


def _realtime_allowed() -> bool:
    import os
    import subprocess
    import sys

    if not hasattr(os, "sched_setscheduler"):
        return False
    code = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=30).returncode == 0


def _policies(pid: int) -> list[tuple[int, int]]:
    """(policy, priority) of every server thread of process ``pid`` (found by its OS thread name)."""
    import os

    from sim.servos.server import server_threads

    return [(os.sched_getscheduler(t), os.sched_getparam(t).sched_priority) for t in server_threads(pid)]


@pytest.mark.realtime
@pytest.mark.skipif(not _realtime_allowed(), reason="SCHED_FIFO is not permitted here")
def test_port_sim_realtime_reaches_the_thread_that_answers():
    """A priority set on the emulator process from outside reaches its main thread only; the thread that
    answers the SDK must be the one under SCHED_FIFO (Linux schedules per thread)."""
    import os

    from embody.stream.simport import start_simulator

    with start_simulator("op3", realtime=29) as sim:
        assert _policies(sim.process.proc.pid) == [(os.SCHED_FIFO, 29)]
        assert sim.realtime == "SCHED_FIFO priority 29"
    with start_simulator("op3") as sim:
        assert _policies(sim.process.proc.pid) == [(os.SCHED_OTHER, 0)]
        assert sim.realtime is None


@pytest.mark.slow  # the CLI streams 4 s, the emulator in its own process
@pytest.mark.realtime
@pytest.mark.skipif(not _realtime_allowed(), reason="SCHED_FIFO is not permitted here")
def test_stream_realtime_makes_the_emulators_server_thread_real_time(tmp_path):
    """`embody stream --port sim --realtime 30`: the CLI streams under SCHED_FIFO with its memory locked,
    and while it streams the emulator's server thread (not just its main thread) runs under SCHED_FIFO
    one priority below the streamer."""
    import os
    import subprocess
    import sys

    import numpy as np

    from embody.robot import load_robot
    from embody.trajectory import Trajectory, save_trajectory

    robot = load_robot("op3")
    t = np.arange(int(4 * robot.rate_hz)) / robot.rate_hz
    pos = np.tile(robot.rest, (len(t), 1))
    pos[:, 0] = 0.1 * np.sin(2 * np.pi * t)
    traj = save_trajectory(Trajectory(robot.joint_names, pos, robot.rate_hz), tmp_path / "t.npz")
    cmd = [sys.executable, "-m", "embody", "stream", str(traj), "--robot", "op3", "--port", "sim",
           "--realtime", "30", "--no-soft-start", "--unvalidated"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen: list[tuple[int, int]] = []
    deadline = time.monotonic() + 60
    while proc.poll() is None and not seen and time.monotonic() < deadline:
        try:
            with open(f"/proc/{proc.pid}/task/{proc.pid}/children") as fh:
                children = [int(c) for c in fh.read().split()]
        except OSError:
            children = []
        for child in children:
            try:
                seen += _policies(child)
            except OSError:
                pass  # the child is gone or not yet named
        time.sleep(0.05)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert seen == [(os.SCHED_FIFO, 29)]
    if os.geteuid() == 0:
        assert "scheduling: SCHED_FIFO priority 30, memory locked; emulator real-time too" in err
    else:  # mlockall needs root or a memlock limit: the memory part of the line may differ
        assert "scheduling: SCHED_FIFO priority 30" in err and "emulator real-time too" in err


def test_broken_robot_yaml_is_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nmjcf: nowhere.xml\njoints: [ {name: a, id: 1, model: XM999} ]\n")
    assert main(["sim-servos", "--robot", str(bad)]) == 2
    assert "error: " in capsys.readouterr().err
    bad.write_text("name: [unclosed\n")
    assert main(["sim-servos", "--robot", str(bad)]) == 2


def test_separate_process_serves_the_sdk_and_records_commands(tmp_path):
    record = tmp_path / "record.jsonl"
    with start_process(robot="op3", wire_timing=True, record=record) as proc:
        assert proc.port.startswith("/dev/")
        port = sdk.PortHandler(proc.port)
        assert port.openPort() and port.setBaudRate(2_000_000)
        ph = sdk.PacketHandler(2.0)
        for _ in range(3):
            model, res, _ = ph.ping(port, 20)
            if res == OK:
                break
        assert (model, res) == (1020, OK)
        gsw = sdk.GroupSyncWrite(port, ph, 116, 4)
        for i in range(1, 21):
            gsw.addParam(i, list((2000 + i).to_bytes(4, "little")))
        assert gsw.txPacket() == OK
        time.sleep(0.05)
        port.closePort()
        assert proc.stop() == 0
    lines = proc.commands()
    goals = {d["id"]: d["value"] for d in lines if d["item"] == "Goal_Position"}
    assert goals == {i: 2000 + i for i in range(1, 21)}


def test_start_process_reports_a_failure_to_start():
    with pytest.raises(SimServosError, match="did not start: error: unknown robot"):
        start_process(robot="no_such_robot")


def test_vanishing_port_looks_like_an_unplugged_adapter():
    with SimulatedBus.from_servos([(1, "XM430-W350")], faults="vanish@0.3") as bus:
        port = sdk.PortHandler(bus.port)
        assert port.openPort() and port.setBaudRate(1_000_000)
        ph = sdk.PacketHandler(2.0)
        assert ph.ping(port, 1)[1] == OK or ph.ping(port, 1)[1] == OK
        assert bus.closed.wait(2.0)
        # the SDK's clearPort (tcflush) or read then fails with EIO, as after unplugging a USB adapter
        with pytest.raises((serial.SerialException, termios.error, OSError)):
            for _ in range(5):
                ph.ping(port, 1)
        port.ser.close()


@pytest.mark.realtime  # a reply 40 ms late must miss the SDK's 18 ms timeout, and others must not
def test_in_process_fault_api_silence_restore_and_hardware_error():
    with SimulatedBus.from_servos([(1, "XM430-W350"), (2, "XM430-W350")]) as bus:
        port = sdk.PortHandler(bus.port)
        assert port.openPort() and port.setBaudRate(1_000_000)
        ph = sdk.PacketHandler(2.0)

        def ping(i):
            for _ in range(3):
                r = ph.ping(port, i)
                if r[1] == OK:
                    break
            return r

        assert ping(2)[1] == OK
        bus.silence(2)
        assert ph.ping(port, 2)[1] == sdk.COMM_RX_TIMEOUT
        bus.restore(2)
        assert ping(2)[1] == OK
        bus.inject_hardware_error(1, 0x20)
        assert ping(1)[2] & 0x80  # Alert bit on every status
        value, res, err = ph.read1ByteTxRx(port, 1, 70)
        assert value == 0x20
        bus.add_fault("crc:2")
        assert ph.ping(port, 2)[1] == sdk.COMM_RX_CORRUPT
        bus.restore()
        bus.add_fault("length:2=1")  # announces one byte more than comes: the SDK waits, then gives up
        assert ph.ping(port, 2)[1] in (sdk.COMM_RX_CORRUPT, sdk.COMM_RX_TIMEOUT)
        bus.restore()
        bus.add_fault("late:2=40")  # 40 ms: past the SDK's 18 ms timeout
        assert ph.ping(port, 2)[1] == sdk.COMM_RX_TIMEOUT
        bus.restore()
        time.sleep(0.06)  # the late reply lands in the input buffer; the next request's clearPort drops it
        assert ping(2)[:2] == (1020, OK)
        port.closePort()


def test_physics_process_serves_the_op3():
    with start_process(robot="op3", physics=True, wire_timing=False) as proc:
        port = sdk.PortHandler(proc.port)
        assert port.openPort() and port.setBaudRate(2_000_000)
        ph = sdk.PacketHandler(2.0)
        res = None
        for _ in range(3):
            _, res, _ = ph.ping(port, 6)
            if res == OK:
                break
            time.sleep(0.05)  # a late reply must not pass for the next request's: let it land, drop it
            port.clearPort()
        assert res == OK
        for _ in range(3):
            pos, res, _ = ph.read4ByteTxRx(port, 6, 132)
            if res == OK:
                break
            time.sleep(0.05)
            port.clearPort()
        assert res == OK and abs(pos - 2048) < 50  # l_el rests at 0 rad in the simulation
        port.closePort()


def test_trace_prints_every_instruction_and_reply():
    import io

    with SimulatedBus.from_servos([(1, "XM430-W350")]) as bus:
        bus.trace = io.StringIO()
        port = sdk.PortHandler(bus.port)
        assert port.openPort() and port.setBaudRate(1_000_000)
        ph = sdk.PacketHandler(2.0)
        for _ in range(5):
            if ph.ping(port, 1)[1] == OK:
                break
        port.closePort()
        lines = bus.trace.getvalue().splitlines()
    # environment.md's probe: this request and this reply (model 1020, firmware 45)
    assert lines[0].endswith("-> ff ff fd 00 01 03 00 01 19 4e")
    assert lines[1].endswith("<- ff ff fd 00 01 07 00 55 00 fc 03 2d 17 43")
