"""Motion core benchmark: BVH read of twh_sample2.bvh and FK of 10,000 frames x 83 joints, one core.

Run from the repository root: ``.venv/bin/python -m bench.bench_motion``. Baselines measured in the
same process: a per-value Python parse of the same frame data, and joint-by-joint FK with scipy
``Rotation`` composition (what a straightforward implementation does).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core, as the targets say; set before numpy loads

import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from bench._report import machine, median_time, write_section  # noqa: E402
from embody.motion import Motion, forward_kinematics, read_bvh  # noqa: E402
from embody.motion.fk import fk_reference  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SAMPLE = (
    Path(os.environ.get("EMBODY_SHARED_DATA", REPO.parent / "shared" / "data"))
    / "genea2023"
    / "twh_sample2.bvh"
)
READ_TARGET_S = 0.3
FK_TARGET_S = 0.2
FK_FRAMES = 10_000


def python_parse(path: Path) -> np.ndarray:
    """Baseline: split every line and float() every value in Python."""
    lines = path.read_text().splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("Frame Time")) + 1
    return np.array([[float(v) for v in ln.split()] for ln in lines[start:] if ln.strip()])


def main() -> int:
    if not SAMPLE.exists():
        print(f"bench_motion: {SAMPLE} not present; nothing measured", file=sys.stderr)
        return 1
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        pinned = "pinned to one core"
    except (AttributeError, OSError):
        pinned = "not pinned"
    size_mb = SAMPLE.stat().st_size / 1e6
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    t_read = median_time(lambda: read_bvh(SAMPLE), runs=7)
    t_read_py = median_time(lambda: python_parse(SAMPLE), runs=3)

    m = read_bvh(SAMPLE)
    reps = -(-FK_FRAMES // m.n_frames)
    big = Motion(
        m.skeleton,
        m.fps,
        np.tile(m.root_translation, (reps, 1))[:FK_FRAMES],
        np.tile(m.rotations, (reps, 1, 1))[:FK_FRAMES],
        np.tile(m.translations, (reps, 1, 1))[:FK_FRAMES],
    )
    t_fk = median_time(lambda: forward_kinematics(big), runs=7)
    t_fk_naive = median_time(lambda: fk_reference(big), runs=3)
    assert np.allclose(forward_kinematics(big)[0], fk_reference(big)[0], atol=1e-9)

    read_row = (
        f"| `read_bvh` twh_sample2.bvh ({size_mb:.1f} MB, {m.n_frames} frames x {m.n_joints} joints, 6 ch) "
        f"| {t_read * 1e3:.0f} ms | <= {READ_TARGET_S * 1e3:.0f} ms "
        f"| per-value Python `float()` parse of the frame numbers only: {t_read_py * 1e3:.0f} ms "
        f"| {t_read_py / t_read:.2f}x |"
    )
    fk_row = (
        f"| `forward_kinematics` {FK_FRAMES:,} frames x {m.n_joints} joints (positions + rotations) "
        f"| {t_fk * 1e3:.0f} ms | <= {FK_TARGET_S * 1e3:.0f} ms "
        f"| joint-by-joint scipy `Rotation` FK (`fk_reference`, positions + rotations): "
        f"{t_fk_naive * 1e3:.0f} ms | {t_fk_naive / t_fk:.1f}x |"
    )
    met = f"read {'yes' if t_read <= READ_TARGET_S else 'NO'}, FK {'yes' if t_fk <= FK_TARGET_S else 'NO'}"
    body = f"""## Motion core (`bench/bench_motion.py`)

Machine: {machine()}; {pinned}, BLAS/OpenMP threads = 1; load average at start {load}.
Command: `.venv/bin/python -m bench.bench_motion` (median of 7 runs; baselines median of 3).

| measurement | time | target | baseline (same process) | ratio baseline / ours |
|---|---|---|---|---|
{read_row}
{fk_row}

`read_bvh` is the whole read: hierarchy, numpy parse of the frames, finiteness checks, Euler -> exp-map
through scipy and unrolling (the baseline only turns text into floats). The FK time includes exp-map
-> matrix conversion. Targets met on this run: {met}.
"""
    print(body)
    write_section("motion", body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
