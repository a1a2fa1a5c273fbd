"""Streaming runtime benchmark: 20 OP3 servos on the emulator (own process, wire timing at 2 Mbps).

Measures, for ``--ticks`` ticks at the robot's 30 Hz: missed deadlines, tick lateness (jitter)
p50/p99/max, CPU % of one core for the streaming process; a bare absolute-deadline sleep loop in the
same process as the baseline (what the machine's scheduler alone gives); the median bus cycle (sync
write + fast sync read of all 20 servos); and the highest loop rate that sustains write + fast read.

    .venv/bin/python -m bench.bench_stream                 # full: 10,000 ticks (333 s)
    .venv/bin/python -m bench.bench_stream --ticks 900     # quick
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import statistics
import time

import numpy as np

import embody  # noqa: F401  (environment defaults)
from bench._report import machine, write_section
from embody.errors import EmbodyError
from embody.robot import load_robot
from embody.stream import DynamixelSink, Streamer, StreamOptions, Telemetry, Thresholds
from embody.stream.schedule import sleep_until
from embody.stream.simport import start_simulator

RATES = (30, 60, 100, 125, 150, 175, 200, 250, 300)


def gesture_frames(robot, n: int, rate: float) -> np.ndarray:
    """Arms and head moving smoothly within their limits (legs at rest), n frames at ``rate``."""
    t = np.arange(n) / rate
    pos = np.tile(robot.rest, (n, 1))
    waves = {
        "r_sho_pitch": (0.4, 0.5),
        "l_sho_pitch": (-0.4, 0.5),
        "r_el": (0.3, 0.4),
        "l_el": (-0.3, 0.4),
        "head_pan": (0.4, 0.3),
        "head_tilt": (-0.2, 0.6),
    }
    offset = {"r_sho_roll": 0.35, "l_sho_roll": -0.35, "r_el": 0.5, "l_el": -0.5}
    names = robot.joint_names
    for name in set(waves) | set(offset):
        k = names.index(name)
        amp, f = waves.get(name, (0.0, 0.0))
        pos[:, k] = robot.rest[k] + offset.get(name, 0.0) + amp * np.sin(2 * np.pi * f * t)
    return np.clip(pos, robot.lower, robot.upper)


def cpu_pressure() -> str:
    try:
        line = open("/proc/pressure/cpu").read().splitlines()[0]
        return line.split("avg300=")[1].split()[0] + " %"
    except (OSError, IndexError):
        return "n/a"


def sleep_baseline(ticks: int, rate: float) -> dict:
    dt = 1.0 / rate
    t0 = time.monotonic() + dt
    late = []
    for k in range(ticks):
        d = t0 + k * dt
        sleep_until(d)
        late.append((time.monotonic() - d) * 1000.0)
    a = np.array(late)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def stream_once(robot, port: str, frames: np.ndarray, rate: float) -> tuple[dict, float, dict]:
    sink = DynamixelSink(robot, port)
    tel = Telemetry(None, {})
    opts = StreamOptions(
        rate_hz=rate,
        soft_start=True,
        end_ramp=False,
        # The benchmark measures timing: a starved emulator on a busy host must not end the run, so
        # the missed-reply abort is off here; incomplete reads are counted and reported instead.
        thresholds=dataclasses.replace(Thresholds.from_mapping(robot.monitoring), max_missed_replies=10**9),
    )
    s = Streamer.for_robot(sink, robot, opts, tel)
    c0, w0 = time.process_time(), time.monotonic()
    try:
        summary = s.run(frames)
    except EmbodyError as exc:  # reported in the table (on an overloaded machine the emulator can starve)
        summary = s.tel.summary
        summary.aborted, summary.reason = True, summary.reason or str(exc)
    cpu = 100.0 * (time.process_time() - c0) / (time.monotonic() - w0)
    stats = dict(sink.bus.stats, incomplete=s.monitor.incomplete)
    return summary.as_dict(), cpu, stats


def bus_cycle(robot, port: str, n: int = 300) -> tuple[float, int]:
    """Median seconds of one sync write + fast sync read of every servo (blocking, back to back), and
    how many of the ``n`` reads came back incomplete."""
    sink = DynamixelSink(robot, port)
    sink.open()
    bus = sink.bus
    ticks = {c.servo_id: c.to_ticks(q) for c, q in zip(sink.codecs, robot.rest, strict=True)}
    times, failed = [], 0
    for _ in range(n):
        t0 = time.perf_counter()
        bus.write_goals(ticks)
        state = bus.read_state("fast")
        if state.missing:
            failed += 1
        else:
            times.append(time.perf_counter() - t0)
    sink.close(torque_off=False)
    return statistics.median(times), failed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=10_000, help="ticks of the 30 Hz run (default 10000)")
    ap.add_argument("--rate-seconds", type=float, default=3.0, help="seconds per rate in the max-rate sweep")
    ap.add_argument("--no-write", action="store_true", help="print only, do not update docs/BENCHMARKS.md")
    ap.add_argument(
        "--realtime",
        action="store_true",
        help="SCHED_FIFO for this process and the emulator (embody stream --realtime)",
    )
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    robot = load_robot("op3")
    rate = robot.rate_hz
    scheduling = "normal scheduling"
    if args.realtime:
        from embody.stream.realtime import request_realtime

        scheduling = request_realtime(50)[1]
    base = sleep_baseline(min(args.ticks, 900), rate)
    with start_simulator("op3", baudrate=2_000_000, wire_timing=True) as sim:
        if args.realtime:
            request_realtime(49, pid=sim.process.proc.pid, lock=False)
        cycle, cycle_failed = bus_cycle(robot, sim.port)
        summary, cpu, stats = stream_once(robot, sim.port, gesture_frames(robot, args.ticks, rate), rate)
        sweep = []
        for r in RATES:
            n = int(args.rate_seconds * r)
            s, c, st = stream_once(robot, sim.port, gesture_frames(robot, n, r), float(r))
            ok = s["missed_deadlines"] <= 0.01 * n and st["incomplete"] <= 0.01 * n and not s["aborted"]
            sweep.append((r, n, s, c, st, ok))
            print(
                f"{r:>4} Hz: missed {s['missed_deadlines']}/{n}, failed reads {st['failed_reads']}, "
                f"p99 {s['jitter_ms']['p99']:.2f} ms, cpu {c:.1f} %, {'ok' if ok else 'NOT sustained'}"
            )
    best = max((r for r, *_, ok in sweep if ok), default=None)
    j = summary["jitter_ms"]
    lines = [
        "## Streaming runtime (`bench/bench_stream.py`)",
        "",
        f"Machine: {machine()}.",
        f"Command: `.venv/bin/python -m bench.bench_stream --ticks {args.ticks}"
        f"{' --realtime' if args.realtime else ''}` ({scheduling}) — 20 OP3 servos "
        "(XM430-W350) on the emulator in its own process (`sim.servos`, wire timing at 2 Mbps, "
        "return delay 0 after configure), the real dynamixel-sdk on the pty, a gesture trajectory "
        "on arms and head.",
        "",
        f"| {args.ticks} ticks at {rate:g} Hz | measured | target |",
        "|---|---|---|",
        f"| completed | {'no: ' + str(summary['reason']) if summary['aborted'] else 'yes'} | yes |",
        f"| ticks run | {summary['ticks']} | {args.ticks} + soft start |",
        f"| missed deadlines | {summary['missed_deadlines']} | 0 |",
        f"| tick lateness p50 / p99 / max | {j['p50']:.3f} / {j['p99']:.3f} / {j['max']:.3f} ms "
        "| p99 <= 1 ms |",
        f"| baseline: bare sleep loop, same process, p50 / p99 / max | {base['p50']:.3f} / "
        f"{base['p99']:.3f} / {base['max']:.3f} ms | (the machine's own scheduling noise) |",
        f"| CPU of the streaming process | {cpu:.1f} % of one core | <= 15 % |",
        f"| ticks without a complete state read | {stats['incomplete']} (reads {stats['reads']}, "
        f"retried {stats['retries']}, corrupt {stats['corrupt']}) | |",
        f"| bus cycle: sync write + fast sync read of 20 servos (median) | {cycle * 1000:.2f} ms "
        f"(~{1 / cycle:.0f} Hz back to back; {cycle_failed} of 300 incomplete) | |",
        f"| highest sustained loop rate (write + fast read of all 20, <= 1 % missed) | "
        f"{best if best is not None else 'none'} Hz | |",
        "",
        f"Rate sweep (each rate for {args.rate_seconds:g} s):",
        "",
        "| rate Hz | frames | ticks sent | missed (late or skipped) | incomplete reads | lateness p99 ms "
        "| CPU % | sustained |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r, n, s, c, st, ok in sweep:
        lines.append(
            f"| {r} | {n} | {s['ticks']} | {s['missed_deadlines']} | {st['incomplete']} | "
            f"{s['jitter_ms']['p99']:.2f} | {c:.1f} | {'yes' if ok else 'no'} |"
        )
    lines += [
        "",
        f"Load average while it ran: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; CPU pressure "
        f"(PSI, share of time some task waited for a CPU, last 5 min): {cpu_pressure()}. The missed-reply "
        "abort is disabled in this benchmark (incomplete reads are counted instead); everything else "
        "is the `embody stream` configuration.",
        "",
        "Lateness is `t_sent - t_sched` of each tick (the goal handed to the OS after its absolute "
        "deadline); a missed deadline is a goal sent after the next tick was due, or a skipped tick. The "
        "loop waits in `select()` for replies and in `clock_nanosleep` for deadlines; it never spins. On a "
        "shared 2-core machine the p99 follows the bare-sleep baseline: compare the two rows.",
    ]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        write_section("stream", text)


if __name__ == "__main__":
    main()
