"""Benchmark: 20-servo sync write + fast sync read round trips per second through the emulator's pty.

The emulator runs in its own process (``python -m sim.servos``), the client is the unmodified
dynamixel-sdk with ``LATENCY_TIMER = 1``. Cases: wire timing at 2 Mbps (what a real OP3 bus allows:
the target is >= 200 round trips/s), no wire timing (the emulator's own cost), and the emulator as a
thread of the client process (what in-process tests pay). Run: ``.venv/bin/python -m bench.bench_emulator``.
"""

from __future__ import annotations

import os
import statistics
import time

import dynamixel_sdk as sdk
import dynamixel_sdk.port_handler as port_handler

from bench._report import machine, write_section
from sim.servos import SimulatedBus, start_process

N_SERVOS = 20
BAUD = 2_000_000
ROUND_TRIPS = 400
RUNS = 5
TARGET = 200.0


def wire_bound_rate(n: int = N_SERVOS, baud: int = BAUD, return_delay_s: float = 2e-6) -> float:
    """Round trips/s if only the wire counted: sync write (14+5n B) + fast read (14+n B, 8+8n B)."""
    nbytes = (14 + 5 * n) + (14 + n) + (8 + 8 * n)
    return 1.0 / (nbytes * 10.0 / baud + return_delay_s)


def measure(port_name: str) -> dict:
    """Throughput (median over RUNS runs of ROUND_TRIPS), per-round-trip latency percentiles, failures."""
    port = sdk.PortHandler(port_name)
    assert port.openPort() and port.setBaudRate(BAUD)
    ph = sdk.PacketHandler(2.0)
    gsw = sdk.GroupSyncWrite(port, ph, 116, 4)
    gsr = sdk.GroupSyncRead(port, ph, 132, 4)
    for i in range(1, N_SERVOS + 1):
        gsw.addParam(i, list((2048).to_bytes(4, "little")))
        gsr.addParam(i)
    failures = 0
    rates, lat = [], []
    for run in range(RUNS + 1):
        t0 = time.perf_counter()
        for k in range(ROUND_TRIPS):
            t1 = time.perf_counter()
            goal = 2048 + (k % 200)
            for i in range(1, N_SERVOS + 1):
                gsw.changeParam(i, list(goal.to_bytes(4, "little")))
            gsw.txPacket()
            ok = gsr.fastSyncRead() == sdk.COMM_SUCCESS
            if run:
                lat.append(time.perf_counter() - t1)
                failures += not ok
        if run:  # the first run warms up
            rates.append(ROUND_TRIPS / (time.perf_counter() - t0))
    port.closePort()
    lat.sort()
    return {"rate": statistics.median(rates), "p50": lat[len(lat) // 2] * 1e3,
            "p99": lat[int(0.99 * len(lat))] * 1e3, "failures": failures, "n": len(lat)}


def main() -> None:
    port_handler.LATENCY_TIMER = 1
    load = os.getloadavg()[0]
    servos = f"1..{N_SERVOS}:XM430-W350"
    regs = {"Return_Delay_Time": 1}  # OP3's dxl_init value (2 us)
    results = {}
    for label, wire in (("separate process, wire timing at 2 Mbps", True),
                        ("separate process, no wire timing", False)):
        with start_process(servos=servos, baud=BAUD, wire_timing=wire, registers=regs) as proc:
            results[label] = measure(proc.port)
    with SimulatedBus.from_servos([(i, "XM430-W350") for i in range(1, N_SERVOS + 1)], baudrate=BAUD,
                                  registers=regs) as bus:
        results["same process (thread), no wire timing"] = measure(bus.port)
    bound = wire_bound_rate()
    load_text = f"{load:.1f}"
    wired = results["separate process, wire timing at 2 Mbps"]["rate"]
    rows = "\n".join(
        f"| {label} | {r['rate']:.0f} | {r['p50']:.2f} ({1e3 / r['p50']:.0f}/s) | {r['p99']:.2f} | "
        f"{r['failures']} of {r['n']} |" for label, r in results.items())
    body = f"""## Servo emulator: 20-servo sync write + fast sync read round trips

Machine: {machine()}
Command: `.venv/bin/python -m bench.bench_emulator` (dynamixel-sdk client, `LATENCY_TIMER = 1`,
{N_SERVOS} x XM430-W350, Return_Delay_Time 1, Goal_Position sync write + Present_Position fast sync read;
median of {RUNS} runs of {ROUND_TRIPS} round trips after one warm-up run)

| Case | Round trips/s | Median round trip, ms (as a rate) | p99, ms | Failed (SDK timeout) |
|---|---|---|---|---|
{rows}

Wire-only bound at 2 Mbps (316 bytes x 10 bits + return delay): {bound:.0f}/s; with wire timing the emulator
reaches {wired / bound:.0%} of it. Target: >= {TARGET:.0f}/s with wire timing at 2 Mbps
({'met' if wired >= TARGET else 'NOT met'}). The SDK busy-waits for replies (one core) and the emulator
needs the other: on a shared 2-core machine other load shows up as the p99 and as timeouts (each costs
the SDK's full 5.5 ms timeout), so rerun on a quiet machine (load average at start: {load_text}).
"""
    print(body)
    write_section("emulator", body)


if __name__ == "__main__":
    main()
