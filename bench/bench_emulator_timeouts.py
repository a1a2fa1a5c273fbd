"""Benchmark: does the emulator keep to the SDK's reply timeouts on a loaded machine?

With the FTDI latency timer at 1 ms (``LATENCY_TIMER = 1``, the usual Linux setting) the unmodified
dynamixel-sdk gives a ping reply ``14 x 0.01 + 2 x 1 + 2 = 4.14`` ms at 1 Mbps before it reports
``COMM_RX_TIMEOUT``. A CI job that drives the emulator with the plain SDK flakes if the emulator misses
that window more often than the pty itself does. This benchmark loads every core with busy processes
(it generates the load itself) and pings, in alternating blocks so both see the same load:

* a bare pty echo (its own process): answers each ping the moment it has read it, with the same bytes
  a servo sends; the floor that the pty and the scheduler alone impose;
* the same echo holding each reply until a real bus would have delivered it (``select()`` until the
  wire time of both packets plus the return delay has passed since it read the ping, as the emulator
  does): the floor for any responder that keeps wire timing;
* the emulator as ``embody sim-servos`` runs it (own process, wire timing at 1 Mbps, factory
  Return_Delay_Time 250 = 0.5 ms), under normal scheduling and, where allowed, with its real-time
  option (``--realtime``: SCHED_FIFO for the emulator, which stands in for servo hardware).

Reported per case: pings that timed out (%), the round trip beyond what the wire and the return
delay account for (p50 / p99, ms), and the answering process's CPU per ping (all its threads, from
``/proc/PID/task/*/schedstat``, during that case's blocks). Run:
``.venv/bin/python -m bench.bench_emulator_timeouts`` (``--pings 3000`` per case by default; ``--hogs``
busy processes, default one per core; ``--compare-tree DIR`` adds the emulator of another checkout).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import subprocess
import sys
import time

import dynamixel_sdk as sdk
import dynamixel_sdk.port_handler as port_handler
import numpy as np

from bench._report import machine, write_section
from embody.servo import tables as T
from sim.servos import packets as P
from sim.servos import start_process

BAUD = 1_000_000
MODEL = "XM430-W350"
BLOCK = 250  # pings per block; the cases alternate block by block
PING_BYTES, STATUS_BYTES = 10, 14  # Protocol 2.0 ping instruction and its status packet


def _hog(stop) -> None:  # one busy core
    x = 0
    while not stop.is_set():
        x = (x * 1103515245 + 12345) % 2**31


def _echo(conn, hold_s: float = 0.0) -> None:
    """A bare pty that answers every Protocol 2.0 ping for id 1 (no parsing beyond length): at once, or
    ``hold_s`` after it read the ping, sleeping in ``select()`` meanwhile as the emulator does."""
    import select
    import tty

    master, slave = os.openpty()
    tty.setraw(slave)
    conn.send(os.ttyname(slave))
    number = T.model_number(MODEL)
    reply = P.status2(1, 0, bytes([number & 0xFF, number >> 8, T.table_for(MODEL).firmware]))
    buf = b""
    while True:
        buf += os.read(master, 4096)
        t_read = time.monotonic()
        while len(buf) >= PING_BYTES:
            buf = buf[PING_BYTES:]
            if hold_s:
                select.select([], [], [], max(0.0, t_read + hold_s - time.monotonic()))
            os.write(master, reply)


def _start_other_tree(tree: str) -> tuple[subprocess.Popen, str]:
    """The emulator of another checkout (``--compare-tree``, e.g. the commit before a change), started
    as ``embody sim-servos`` would run it, with that checkout's code first on the path."""
    env = dict(os.environ, PYTHONPATH=tree)
    cmd = [sys.executable, "-m", "sim.servos", "--servos", f"1:{MODEL}", "--baud", str(BAUD), "--wire-timing"]
    proc = subprocess.Popen(cmd, cwd=tree, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            text=True)
    port = proc.stdout.readline().strip()
    if not port.startswith("/dev/"):
        proc.kill()
        raise SystemExit(f"error: --compare-tree {tree}: its emulator did not start")
    return proc, port


def _expected_s(return_delay_s: float) -> float:
    """What a real bus takes for a ping at BAUD: both packets on the wire plus the return delay."""
    return (PING_BYTES + STATUS_BYTES) * 10.0 / BAUD + return_delay_s


def _cpu_s(pid: int) -> float:
    """CPU time of every thread of process ``pid`` so far (the scheduler's own ns count)."""
    total = 0
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{tid}/schedstat") as fh:
                total += int(fh.read().split()[0])
        except (FileNotFoundError, ProcessLookupError):
            pass
    return total * 1e-9


class _Case:
    def __init__(self, label: str, port_name: str, expected_s: float, pid: int) -> None:
        self.label, self.expected_s, self.pid = label, expected_s, pid
        self.port = sdk.PortHandler(port_name)
        assert self.port.openPort() and self.port.setBaudRate(BAUD)
        self.ph = sdk.PacketHandler(2.0)
        self.rtt: list[float] = []
        self.timeouts = 0
        self.cpu_s = 0.0  # the answering process's CPU during this case's blocks

    def block(self, n: int) -> None:
        c0 = _cpu_s(self.pid)
        self._pings(n)
        self.cpu_s += _cpu_s(self.pid) - c0

    def _pings(self, n: int) -> None:
        for _ in range(n):
            t0 = time.perf_counter()
            _, result, _ = self.ph.ping(self.port, 1)
            dt = time.perf_counter() - t0
            if result == sdk.COMM_SUCCESS:
                self.rtt.append(dt - self.expected_s)
            else:
                self.timeouts += 1
                time.sleep(0.01)  # let a late reply land, then drop it: it must not answer the next ping
                self.port.clearPort()

    def row(self) -> str:
        n = len(self.rtt) + self.timeouts
        ms = np.asarray(self.rtt) * 1e3
        return (f"| {self.label} | {n} | {100.0 * self.timeouts / n:.2f} | "
                f"{np.percentile(ms, 50):.2f} / {np.percentile(ms, 99):.2f} | {1e6 * self.cpu_s / n:.0f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pings", type=int, default=3000, help="pings per case (default 3000)")
    ap.add_argument("--hogs", type=int, default=os.cpu_count() or 2, help="busy processes (default: cores)")
    ap.add_argument("--compare-tree", action="append", default=[], metavar="DIR",
                    help="also ping the emulator of this checkout (e.g. `git archive` of an earlier commit); "
                         "repeatable")
    args = ap.parse_args()
    port_handler.LATENCY_TIMER = 1
    rdt_s = T.table_for(MODEL)["Return_Delay_Time"].default * 2e-6
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe()
    echo = ctx.Process(target=_echo, args=(child,), daemon=True)
    echo.start()
    echo_port = parent.recv()
    held = ctx.Process(target=_echo, args=(child, _expected_s(rdt_s)), daemon=True)  # as the emulator holds
    held.start()
    held_port = parent.recv()
    procs = [start_process(servos=f"1:{MODEL}", baud=BAUD, wire_timing=True)]
    cases = [_Case("bare pty echo (answers at once)", echo_port, 0.0, echo.pid),
             _Case("bare pty echo holding the reply for its wire + return delay time", held_port,
                   _expected_s(rdt_s), held.pid),
             _Case("emulator process, normal scheduling", procs[0].port, _expected_s(rdt_s),
                   procs[0].proc.pid)]
    others = []
    for tree in args.compare_tree:
        other, other_port = _start_other_tree(tree)
        others.append(other)
        rev = subprocess.run(["git", "-C", tree, "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True).stdout.strip()
        label = f"emulator of {rev or os.path.basename(tree.rstrip('/'))}, normal scheduling"
        cases.append(_Case(label, other_port, _expected_s(rdt_s), other.pid))
    rt = start_process(servos=f"1:{MODEL}", baud=BAUD, wire_timing=True, realtime=True)
    procs.append(rt)
    cases.append(_Case(f"emulator process, --realtime ({rt.realtime or 'refused'})", rt.port,
                       _expected_s(rdt_s), rt.proc.pid))
    stop = ctx.Event()
    hogs = [ctx.Process(target=_hog, args=(stop,), daemon=True) for _ in range(args.hogs)]
    load0 = os.getloadavg()[0]
    for h in hogs:
        h.start()
    try:
        for c in cases:  # warm-up, not counted
            c.block(20)
            c.rtt.clear()
            c.timeouts = 0
            c.cpu_s = 0.0
        done = 0
        while done < args.pings:
            n = min(BLOCK, args.pings - done)
            for c in cases:
                c.block(n)
            done += n
    finally:
        stop.set()
        for h in hogs:
            h.join(2)
        for c in cases:
            c.port.closePort()
        for p in procs:
            p.stop()
        for other in others:
            other.terminate()
            other.wait(5)
        echo.kill()
        held.kill()
    rows = "\n".join(c.row() for c in cases)
    cores = os.cpu_count() or 1
    busy = (f" The machine was already busy before the hogs started (load average {load0:.1f} on {cores} "
            "cores): these figures are preliminary; rerun on a quiet machine." if load0 > 0.5 * cores else "")
    compare = "".join(f" --compare-tree {tree}" for tree in args.compare_tree)
    body = f"""## Emulator reply timeouts under CPU load (`bench/bench_emulator_timeouts.py`)

Machine: {machine()}
Command: `.venv/bin/python -m bench.bench_emulator_timeouts --pings {args.pings}{compare}` — {args.hogs} busy
processes load every core; the unmodified dynamixel-sdk pings one {MODEL} at {BAUD // 1000} kbps with
`LATENCY_TIMER = 1` (ping timeout 4.14 ms), the cases alternating in blocks of {BLOCK} so they share the
load; load average before the hogs started: {load0:.1f}.

| Case | Pings | Timed out, % | Round trip beyond wire + return delay, p50 / p99 ms | CPU per ping, us |
|---|---|---|---|---|
{rows}

The first echo's "beyond" is its whole round trip (it answers at once); for the others it is what is
left after the {1e3 * _expected_s(rdt_s):.2f} ms that the wire at 1 Mbps and the factory return delay
(0.5 ms) take on a real bus. The holding echo is the floor for any responder that keeps wire timing:
the SDK busy-polls for the reply, and the longer it polls the likelier a loaded scheduler takes its
CPU away before the reply is read. Aim (issue 14): no more timeouts than the bare echo plus 0.1 %.{busy}
"""
    print(body)
    write_section("emulator_timeouts", body)


if __name__ == "__main__":
    main()
