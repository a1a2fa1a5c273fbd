"""Run the simulated bus as its own process (timing realism) and the options both CLIs share.

``embody sim-servos`` and ``python -m sim.servos`` parse the same options (:func:`add_arguments`),
build the bus (:func:`bus_from_args`), print the pty path as the first stdout line and serve until
SIGINT/SIGTERM (:func:`serve`). :func:`start_process` starts that process from Python and returns once
the port exists.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import select
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from embody.errors import EmbodyError
from sim.servos.bus import BusConfigError
from sim.servos.server import SimulatedBus, server_threads


class SimServosError(EmbodyError, ValueError):
    """Bad options for the simulated bus (exit 2)."""


REALTIME_PRIORITY = 49  # one below `embody stream --realtime`'s default 50: the streamer keeps precedence


def add_arguments(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--robot",
                     help="robot name (op3, poppy_torso) or YAML path: servo ids, models, protocol, baud")
    src.add_argument("--servos", help="explicit servos instead of a robot, e.g. '1..20:XM430-W350' or "
                                      "'1:MX-28,2:AX-12A'")
    p.add_argument("--bus", default=None,
                   help="with --robot on several adapters (buses: in its YAML): emulate this bus only")
    p.add_argument("--protocol", type=float, default=None, help="with --servos: 1.0 or 2.0 (default 2.0)")
    p.add_argument("--baud", type=int, default=None, help="baud rate for wire timing (default: the robot's)")
    p.add_argument("--wire-timing", action=argparse.BooleanOptionalAction, default=True,
                   help="hold replies back as a real bus would: 10 bits/byte at the baud + return delay "
                        "(default on; --no-wire-timing answers at memory speed)")
    p.add_argument("--strict-baud", action="store_true",
                   help="servos only hear a client whose port baud rate matches their Baud_Rate register")
    p.add_argument("--physics", action="store_true",
                   help="present positions come from a MuJoCo simulation of the robot driven by the goals")
    p.add_argument("--faults", default=None, help="fault script, e.g. 'silent:3@2-4,hwerror:5=overload@6' "
                                                  "(see docs/servos.md)")
    p.add_argument("--registers", default=None,
                   help="register overrides for every servo, e.g. 'Return_Delay_Time=0'")
    p.add_argument("--servo-registers", default=None,
                   help="register overrides for single servos, e.g. '3:Baud_Rate=1,5:Return_Delay_Time=250' "
                        "(with --strict-baud: a servo left at another baud rate)")
    p.add_argument("--trace", action="store_true", help="print every instruction and reply (hex) on stderr")
    p.add_argument("--record", default=None,
                   help="write every command the servos received to this JSONL at exit")
    p.add_argument("--realtime", type=int, nargs="?", const=REALTIME_PRIORITY, default=None,
                   metavar="PRIORITY",
                   help="serve under SCHED_FIFO (default priority %(const)s) with locked memory, if "
                        "permitted: the emulator stands in for servo hardware, which answers whatever the "
                        "host is doing")


def parse_servo_list(text: str) -> list[tuple[int, str]]:
    out: list[tuple[int, str]] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        m = re.fullmatch(r"(\d+)(?:\.\.(\d+))?:([A-Za-z0-9\-]+)", part)
        if not m:
            raise SimServosError(f"--servos: expected ID[..ID]:MODEL, got {part!r}")
        a = int(m.group(1))
        b = int(m.group(2)) if m.group(2) else a
        if b < a:
            raise SimServosError(f"--servos: empty id range {part!r}")
        out += [(i, m.group(3)) for i in range(a, b + 1)]
    if not out:
        raise SimServosError("--servos: no servos given")
    return out


def parse_registers(text: str | None) -> dict[str, int]:
    if not text:
        return {}
    out = {}
    for part in text.split(","):
        if not part.strip():
            continue
        name, sep, value = part.partition("=")
        try:
            if not sep:
                raise ValueError
            out[name.strip()] = int(value.strip(), 0)
        except ValueError:
            raise SimServosError(f"--registers: expected NAME=INT, got {part.strip()!r}") from None
    return out


def parse_servo_registers(text: str | None) -> dict[int, dict[str, int]]:
    """``'3:Baud_Rate=1,5:Return_Delay_Time=250'`` -> ``{3: {"Baud_Rate": 1}, 5: {...}}``."""
    out: dict[int, dict[str, int]] = {}
    for part in (text or "").split(","):
        if not part.strip():
            continue
        sid, sep, rest = part.partition(":")
        if not sep or not sid.strip().isdigit():
            raise SimServosError(f"--servo-registers: expected ID:NAME=INT, got {part.strip()!r}")
        out.setdefault(int(sid), {}).update(parse_registers(rest))
    return out


def bus_from_args(args: argparse.Namespace) -> SimulatedBus:
    """Build (not start) the bus the options describe; every problem is a one-line SimServosError."""
    registers = parse_registers(getattr(args, "registers", None))
    rt = getattr(args, "realtime", None)
    if rt is not None and not 1 <= rt <= 99:
        raise SimServosError(f"--realtime priority must be 1..99, got {rt}")
    kwargs = dict(wire_timing=args.wire_timing, faults=args.faults, registers=registers,
                  strict_baud=getattr(args, "strict_baud", False),
                  servo_registers=parse_servo_registers(getattr(args, "servo_registers", None)))
    try:
        if args.robot:
            from embody.robot import load_robot

            spec = _one_bus(load_robot(args.robot), getattr(args, "bus", None), args.physics)
            if args.protocol is not None and float(args.protocol) != spec.bus.protocol:
                raise SimServosError(f"--protocol {args.protocol} contradicts {spec.path.name} "
                                     f"(bus.protocol {spec.bus.protocol})")
            return SimulatedBus.from_robot(spec, baudrate=args.baud, physics=args.physics, **kwargs)
        if getattr(args, "bus", None):
            raise SimServosError("--bus needs --robot (the bus is one of the robot's buses:)")
        if args.physics:
            raise SimServosError("--physics needs --robot (the MJCF comes from the robot description)")
        servos = parse_servo_list(args.servos)
        protocol = 2.0 if args.protocol is None else float(args.protocol)
        return SimulatedBus.from_servos(servos, protocol=protocol, baudrate=args.baud or 1_000_000, **kwargs)
    except BusConfigError as exc:
        raise SimServosError(str(exc)) from None


def _one_bus(spec, bus: str | None, physics: bool):
    """The servos one emulator serves: the robot's one bus, or its bus ``bus`` (one emulator per
    adapter, as the real robot has one per adapter)."""
    if bus is None:
        if spec.buses:
            raise SimServosError(f"robot {spec.name} has {len(spec.buses)} buses ({', '.join(spec.buses)}): "
                                 "give --bus NAME (one emulator per bus)")
        return spec
    if bus not in spec.buses:
        have = f"buses {', '.join(spec.buses)}" if spec.buses else "one bus (no buses: in its YAML)"
        raise SimServosError(f"--bus {bus}: robot {spec.name} has {have}")
    if physics:
        raise SimServosError("--physics simulates the whole robot: not available for one bus of several")
    return spec.on_bus(bus)


def record_lines(sb: SimulatedBus) -> list[dict]:
    lines = []
    for s in sb.servos.values():
        for c in s.commands:
            lines.append({"t": round(c.t - sb.bus.t_start, 6), "id": s.id, "instruction": c.instruction,
                          "address": c.address, "data": c.data.hex(), "error": c.error, "item": c.item,
                          "value": c.value})
    lines.sort(key=lambda d: d["t"])
    return lines


def write_record(sb: SimulatedBus, path: str | os.PathLike) -> None:
    with open(path, "w") as fh:
        for line in record_lines(sb):
            fh.write(json.dumps(line) + "\n")


def serve(args: argparse.Namespace) -> int:
    """Start the bus, print its port, serve until SIGINT/SIGTERM, until the port vanishes or until the
    parent process exits."""
    sb = bus_from_args(args)
    if getattr(args, "trace", False):
        sb.trace = sys.stderr
    done = threading.Event()

    def _on_signal(signum, frame):  # noqa: ARG001
        done.set()

    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    if getattr(args, "realtime", None) is not None:
        # Before the server thread exists: Linux scheduling is per thread, and a new thread inherits it.
        from embody.stream.realtime import request_realtime

        _, line = request_realtime(args.realtime)
        print(f"sim-servos: scheduling: {line}", file=sys.stderr, flush=True)
    sb.start()
    try:
        print(sb.port, flush=True)
        print(f"sim-servos: {len(sb.servos)} servos, protocol {sb.bus.protocol}, baud {sb.baudrate}, "
              f"wire timing {'on' if sb.wire_timing else 'off'}, physics {'on' if sb.bus.physics else 'off'}",
              file=sys.stderr, flush=True)
        parent = os.getppid()
        while not done.wait(0.1):
            if os.getppid() != parent:
                print("sim-servos: parent process gone, stopping", file=sys.stderr, flush=True)
                break  # never outlive the program that started us (no orphaned emulators)
            if sb.closed.is_set():
                print("sim-servos: port vanished (fault)", file=sys.stderr, flush=True)
                break
            if sb.error is not None:
                raise sb.error
    finally:
        sb.stop()
        for s, h in old.items():
            signal.signal(s, h)
        if args.record:
            write_record(sb, args.record)
    return 0


@dataclass
class BusProcess:
    """A simulated bus in a child process; ``port`` is its pty. Stop it (or use ``with``) when done."""

    proc: subprocess.Popen
    port: str
    record: Path | None = None
    realtime: str | None = None  # "SCHED_FIFO priority N" when the process runs under it
    _stderr: list[str] = field(default_factory=list)

    def stop(self, timeout: float = 5.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for fh in (self.proc.stdout, self.proc.stderr):
            if fh:
                fh.close()
        return self.proc.returncode

    def commands(self) -> list[dict]:
        """After :meth:`stop`: every command the servos received (needs ``record=True``)."""
        if self.record is None or not self.record.exists():
            return []
        return [json.loads(line) for line in self.record.read_text().splitlines() if line.strip()]

    def __enter__(self) -> BusProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def start_process(*, robot: str | None = None, servos: str | list[tuple[int, str]] | None = None,
                  protocol: float | None = None, baud: int | None = None, wire_timing: bool = False,
                  physics: bool = False, faults: str | None = None, registers: dict[str, int] | None = None,
                  record: str | os.PathLike | None = None, timeout: float = 20.0,
                  realtime: bool | int = False, strict_baud: bool = False,
                  servo_registers: str | None = None, bus: str | None = None) -> BusProcess:
    """Start ``python -m sim.servos`` and return once it printed its pty path. ``realtime`` asks for
    SCHED_FIFO (True: the default priority); :attr:`BusProcess.realtime` says whether it was granted."""
    cmd = [sys.executable, "-m", "sim.servos"]
    if robot is not None:
        cmd += ["--robot", str(robot)]
        if bus is not None:
            cmd += ["--bus", bus]
    elif servos is not None:
        text = servos if isinstance(servos, str) else ",".join(f"{i}:{m}" for i, m in servos)
        cmd += ["--servos", text]
    else:
        raise SimServosError("start_process needs robot= or servos=")
    if protocol is not None:
        cmd += ["--protocol", str(protocol)]
    if baud is not None:
        cmd += ["--baud", str(baud)]
    cmd.append("--wire-timing" if wire_timing else "--no-wire-timing")
    if physics:
        cmd.append("--physics")
    if faults:
        cmd += ["--faults", faults]
    if registers:
        cmd += ["--registers", ",".join(f"{k}={v}" for k, v in registers.items())]
    if record is not None:
        cmd += ["--record", str(record)]
    if realtime:
        cmd += ["--realtime", str(REALTIME_PRIORITY if realtime is True else int(realtime))]
    if strict_baud:
        cmd.append("--strict-baud")
    if servo_registers:
        cmd += ["--servo-registers", servo_registers]
    repo = Path(__file__).resolve().parents[2]
    env = dict(os.environ)
    env["PYTHONPATH"] = str(repo) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + timeout
    line = ""
    while time.monotonic() < deadline:
        r, _, _ = select.select([proc.stdout], [], [], 0.1)
        if r:
            line = proc.stdout.readline().strip()
            break
        if proc.poll() is not None:
            break
    if not line.startswith("/dev/"):
        if proc.poll() is None:
            proc.kill()
        err = (proc.stderr.read() or "").strip() if proc.stderr else ""
        proc.wait()
        raise SimServosError(f"simulated bus did not start: {err.splitlines()[-1] if err else 'no output'}")
    return BusProcess(proc, line, Path(record) if record is not None else None, _scheduling(proc.pid))


def _scheduling(pid: int) -> str | None:
    """``"SCHED_FIFO priority N"`` if the thread that answers the host in process ``pid`` runs under
    SCHED_FIFO, else None (Linux schedules per thread: the process's main thread says nothing)."""
    tids = server_threads(pid)
    try:
        if tids and all(os.sched_getscheduler(t) == os.SCHED_FIFO for t in tids):
            return f"SCHED_FIFO priority {os.sched_getparam(tids[0]).sched_priority}"
    except (AttributeError, OSError):
        pass
    return None
