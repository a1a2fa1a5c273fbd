"""Avatar benchmark: VRM retargeting throughput, VMC bundle cost per frame, and what an avatar adds to
the streamer's tick.

Run: ``.venv/bin/python -m bench.bench_avatar`` from the repository root (needs ../shared/data).
"""

from __future__ import annotations

import os
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from bench._report import machine, median_time, write_section
from embody.avatar.streaming import stream_avatars
from embody.avatar.vmc import VMCSink
from embody.avatar.vrm import bind, load_vrm_mapping, retarget_vrm
from embody.motion import read_bvh

DATA = Path(os.environ.get("EMBODY_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
CLIP = DATA / "genea2023" / "twh_sample1.bvh"
TICKS = 300
RATE = 30.0


class _Timed:
    def __init__(self, sink):
        self.sink, self.ms = sink, []

    def open(self):
        self.sink.open()

    def send(self, k, t, goal=None):
        t0 = time.perf_counter()
        self.sink.send(k, t, goal)
        self.ms.append((time.perf_counter() - t0) * 1e3)

    def close(self):
        self.sink.close()


_COUNTER = """
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
s.bind(("127.0.0.1", int(sys.argv[1])))
s.settimeout(3.0)
n = 0
try:
    while True:
        s.recv(65536)
        n += 1
except TimeoutError:
    pass
print(n)
"""


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _pct(values, q):
    return float(np.percentile(np.asarray(values), q))


def main() -> None:
    motion = read_bvh(CLIP)
    mapping = load_vrm_mapping("twh")
    t_bind = median_time(lambda: bind(mapping, motion.skeleton), runs=5)
    t_retarget = median_time(lambda: retarget_vrm(motion, mapping), runs=5)
    anim = retarget_vrm(motion, mapping)
    sink = VMCSink(anim, "127.0.0.1", 9)
    n = 200
    t_bundle = median_time(lambda: [sink.bundle(k, k / RATE) for k in range(n)], runs=5) / n
    t_ref = median_time(lambda: [sink.reference_bundle(k, k / RATE) for k in range(n)], runs=3) / n
    size = len(sink.bundle(0, 0.0))

    # The streamer alone (no robot, no avatar) vs with a VMC avatar to a live receiver in another
    # process (a receiver thread in this one would compete for the GIL and inflate the figures).
    base = stream_avatars([], TICKS, RATE)
    port = _free_port()
    child = subprocess.Popen([sys.executable, "-c", _COUNTER, str(port)], stdout=subprocess.PIPE, text=True)
    time.sleep(1.0)
    timed = _Timed(VMCSink(anim, "127.0.0.1", port))
    with_avatar = stream_avatars([timed], TICKS, RATE)
    received = int(child.communicate(timeout=30)[0].strip() or 0)
    jb, ja = base.jitter(), with_avatar.jitter()
    period_ms = 1000.0 / RATE
    rows = [
        ("VRM mapping bound to the TWH skeleton (once per run)", f"{t_bind * 1e3:.1f} ms", "-"),
        (
            f"VRM retarget, {motion.n_frames} TWH frames ({len(anim.bones)} bones)",
            f"{t_retarget * 1e3:.0f} ms = {motion.n_frames / t_retarget:,.0f} frames/s",
            ">> 30 frames/s",
        ),
        (
            "VMC bundle per frame: layout-once + float overwrite vs python-osc's builder (baseline)",
            f"{t_bundle * 1e6:.1f} us vs {t_ref * 1e3:.2f} ms ({t_ref / t_bundle:,.0f}x), {size} bytes",
            f"< 10% of the {period_ms:.1f} ms period",
        ),
        (
            "avatar work per tick in the loop (build + send), p50 / p99",
            f"{statistics.median(timed.ms):.2f} / {_pct(timed.ms, 99):.2f} ms",
            "< 10% of the period",
        ),
        (
            "streamer lateness, no avatar: p50 / p99 / max",
            f"{jb['p50']:.3f} / {jb['p99']:.3f} / {jb['max']:.3f} ms",
            "-",
        ),
        (
            "streamer lateness, with avatar: p50 / p99 / max",
            f"{ja['p50']:.3f} / {ja['p99']:.3f} / {ja['max']:.3f} ms",
            "same as without",
        ),
        (
            f"missed deadlines over {TICKS} ticks at {RATE:g} Hz, without / with avatar",
            f"{base.missed_deadlines} / {with_avatar.missed_deadlines}",
            "0 / 0",
        ),
        ("bundles received on loopback (another process) / sent", f"{received} / {with_avatar.ticks}", "all"),
    ]
    table = "\n".join(f"| {a} | {b} | {c} |" for a, b, c in rows)
    body = f"""## Avatar (VRM retarget + VMC sink)

Machine: {machine()}
Command: `.venv/bin/python -m bench.bench_avatar`

| figure | value | target |
|---|---|---|
{table}

The avatar's send runs after the tick's write (the lateness is measured at the write), so what it costs
shows as work per tick, not as lateness of the robot's goal; both runs are one process, one after the
other, on the same machine.
"""
    write_section("avatar", body)
    print(body)


if __name__ == "__main__":
    main()
