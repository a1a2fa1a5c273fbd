"""Tick punctuality under CPU load, normal scheduling vs SCHED_FIFO (``embody stream --realtime``).

A robot computer also runs the retargeter, audio and whatever else; this benchmark loads every core
with busy processes and measures, in one process, (1) a bare absolute-deadline sleep loop and (2) the
real streamer driving 20 OP3 servos on the emulator (own process, wire timing at 2 Mbps), each with
normal scheduling and then under SCHED_FIFO. In the SCHED_FIFO run the emulator process gets SCHED_FIFO
too: it stands in for servo hardware, which does not compete for the host's CPU. Needs root (or
CAP_SYS_NICE) for the SCHED_FIFO rows.

    .venv/bin/python -m bench.bench_realtime            # 600 ticks per run (about 2 minutes)
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time

import numpy as np

import embody  # noqa: F401  (environment defaults)
from bench._report import machine, write_section
from bench.bench_stream import gesture_frames, stream_once
from embody.robot import load_robot
from embody.stream.realtime import request_realtime, reset_scheduling
from embody.stream.schedule import sleep_until
from embody.stream.simport import start_simulator


def _hog(stop) -> None:  # one busy core
    x = 0
    while not stop.is_set():
        x = (x * 1103515245 + 12345) % 2**31


def sleep_loop(ticks: int, rate: float) -> dict:
    dt = 1.0 / rate
    t0 = time.monotonic() + dt
    late = np.empty(ticks)
    for k in range(ticks):
        d = t0 + k * dt
        sleep_until(d)
        late[k] = (time.monotonic() - d) * 1000.0
    return {
        "p50": float(np.percentile(late, 50)),
        "p99": float(np.percentile(late, 99)),
        "max": float(late.max()),
        "missed": int((late > dt * 1000.0).sum()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=600, help="ticks per run (default 600 = 20 s at 30 Hz)")
    ap.add_argument("--hogs", type=int, default=os.cpu_count() or 2, help="busy processes (default: cores)")
    args = ap.parse_args()
    robot = load_robot("op3")
    rate = robot.rate_hz
    frames = gesture_frames(robot, args.ticks, rate)
    stop = mp.Event()
    hogs = [mp.Process(target=_hog, args=(stop,), daemon=True) for _ in range(args.hogs)]
    for h in hogs:
        h.start()
    rows = []
    try:
        for mode in ("normal", "SCHED_FIFO"):
            note = "normal scheduling"
            if mode == "SCHED_FIFO":
                granted, note = request_realtime(50)
                if not granted:
                    rows.append((mode, None, None, note))
                    continue
            base = sleep_loop(args.ticks, rate)
            with start_simulator("op3", baudrate=2_000_000, wire_timing=True,
                                 realtime=49 if mode == "SCHED_FIFO" else False) as sim:
                summary, cpu, stats = stream_once(robot, sim.port, frames, rate)
            rows.append((mode, base, (summary, cpu, stats), note))
            print(mode, base, summary["jitter_ms"], summary["missed_deadlines"], stats["incomplete"])
    finally:
        reset_scheduling()
        stop.set()
        for h in hogs:
            h.join(timeout=5)
    lines = [
        "## Tick punctuality under CPU load: normal scheduling vs SCHED_FIFO (`bench/bench_realtime.py`)",
        "",
        f"Machine: {machine()}.",
        f"Command: `.venv/bin/python -m bench.bench_realtime --ticks {args.ticks}` — {args.hogs} busy "
        f"processes keep every core loaded; {args.ticks} ticks at {rate:g} Hz per run; the streamer "
        "drives 20 OP3 servos on the emulator (own process, wire timing at 2 Mbps), as `embody stream` "
        "does; in the SCHED_FIFO run the emulator process is real-time too (it stands in for hardware).",
        "",
        "| scheduling | bare sleep loop lateness p50 / p99 / max ms (missed) | streamer lateness p50 / p99 / "
        "max ms | missed deadlines | incomplete state reads | streamer CPU % |",
        "|---|---|---|---|---|---|",
    ]
    for mode, base, run, note in rows:
        if run is None:
            lines.append(f"| {mode} | {note} | | | | |")
            continue
        summary, cpu, stats = run
        j = summary["jitter_ms"]
        lines.append(
            f"| {mode} ({note}) | {base['p50']:.3f} / {base['p99']:.3f} / {base['max']:.3f} "
            f"({base['missed']}) | "
            f"{j['p50']:.3f} / {j['p99']:.3f} / {j['max']:.3f} | {summary['missed_deadlines']} | "
            f"{stats['incomplete']} | {cpu:.1f} |"
        )
    lines += [
        "",
        "Lateness is how long after its absolute deadline each tick's goal went out. Under load a normal "
        "process waits for the scheduler, which SCHED_FIFO removes on a real machine; what a bare sleep "
        "loop still shows under SCHED_FIFO is the host's own scheduling of the virtual CPUs (steal time), "
        "which no guest-side priority can remove. See docs/hardware.md, 'Real-time scheduling'.",
    ]
    write_section("realtime", "\n".join(lines))


if __name__ == "__main__":
    main()
