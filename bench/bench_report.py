"""Benchmark: writing the report page (`embody validate --html`) on one CPU core, against the page code
of git revision ``BASELINE_REV`` (a new matplotlib figure per plot, automatic title placement) loaded in
the same process, on the same validation report; the two pages' figures are compared pixel by pixel.

Input: 10 s of 30 fps OP3 gesture (bench_validate's) with the left arm swung into the torso from 3 s, so
the page has a first failing frame to mark. CPU time of the process (robust to other load), median.

Run: ``.venv/bin/python -m bench.bench_report`` from the repository root (needs git for the baseline).
"""

from __future__ import annotations

import base64
import importlib.util
import io
import os
import re
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

import numpy as np

import embody  # noqa: F401  (MUJOCO_GL before mujoco)
from bench._report import machine, write_section
from bench.bench_validate import FPS, gesture, median_cpu
from embody import report as ours
from embody.report import validation_plots
from embody.robot import load_robot
from embody.trajectory import Trajectory
from sim.validate import validate

BASELINE_REV = "5a2cb85"  # the page code before figures were reused (issue 17 follow-up)
SECONDS = 10.0
RUNS = 5
ROOT = Path(__file__).resolve().parents[1]
MODULES = ("html", "validation_plots", "retarget_plots", "__init__")


def baseline_package(rev: str) -> types.ModuleType:
    """embody/report/* as of ``rev``, imported as the package ``report_<rev>`` (its own imports renamed)."""
    name = f"report_{rev}"
    d = Path(tempfile.mkdtemp()) / name
    d.mkdir()
    for mod in MODULES:
        src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:embody/report/{mod}.py"], check=True,
                             capture_output=True, text=True).stdout
        (d / f"{mod}.py").write_text(src.replace("embody.report", name))
    found = importlib.util.spec_from_file_location(name, d / "__init__.py",
                                                   submodule_search_locations=[str(d)])
    pkg = importlib.util.module_from_spec(found)
    sys.modules[name] = pkg
    found.loader.exec_module(pkg)
    return pkg


def figures(page: Path) -> list[np.ndarray]:
    from PIL import Image

    pngs = re.findall(r'src="data:image/png;base64,([^"]+)"', page.read_text())
    return [np.asarray(Image.open(io.BytesIO(base64.b64decode(p))).convert("RGB")) for p in pngs]


def main() -> None:
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        core = "pinned to one core"
    except (AttributeError, OSError):
        core = "not pinned"
    spec = load_robot("op3")
    q = gesture(spec, SECONDS)
    n = len(q)
    q[:, spec.index("l_sho_roll")] += np.radians(np.clip(np.arange(n) - 3 * FPS, 0, 30) * 3.0)
    report = validate(spec, Trajectory(spec.joint_names, q, FPS), source="bench gesture")
    base = baseline_package(BASELINE_REV)
    out = Path(tempfile.mkdtemp())
    ours.write_page(out / "ours.html", report)  # warm-up: imports, fonts, the offscreen GL context
    base.write_page(out / "base.html", report)
    a, b = figures(out / "ours.html"), figures(out / "base.html")
    same = len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    t_ours = median_cpu(lambda: ours.write_page(out / "ours.html", report), RUNS)
    t_base = median_cpu(lambda: base.write_page(out / "base.html", report), RUNS)
    t_still = median_cpu(lambda: ours._still(validation_plots.context(report), (640, 360)), RUNS)
    md = (
        "## Report page (`bench/bench_report.py`)\n\n"
        f"Machine: {machine()}; {core}; load average at start "
        f"{', '.join(f'{x:.1f}' for x in os.getloadavg())}.\n\n"
        "Command: `.venv/bin/python -m bench.bench_report`\n\n"
        f"Input: the validation page of {SECONDS:g} s of {FPS:g} fps OP3 gesture ({n} frames, the left arm "
        f"into the torso from 3 s: verdict {'PASSED' if report.passed else 'FAILED'}), {len(a)} figures "
        f"(the still frame, body-pair distances, balance, one per driven joint). CPU time of `write_page`, "
        f"median of {RUNS} runs; baseline: the page code of git {BASELINE_REV} (a new matplotlib figure per "
        "plot, automatic title placement), loaded in the same process.\n\n"
        "| what | CPU time |\n|---|---|\n"
        f"| baseline page ({BASELINE_REV}) | {t_base:.2f} s |\n"
        f"| page now: one figure per layout redrawn per joint/term, titles placed at the top | "
        f"{t_ours:.2f} s |\n"
        f"| speed-up | {t_base / t_ours:.2f}x |\n"
        f"| of which the still frame (`sim.render.still`, 640x360, 4x MSAA) | "
        f"{t_still:.2f} s |\n\n"
        f"Figures pixel-identical to the baseline's: {'yes' if same else 'NO'} "
        f"({len(a)} PNGs compared). What is left of the plots is mostly matplotlib drawing text: FreeType "
        "laying out and rasterising glyphs is about half of a figure's drawing (cProfile), the same for a "
        "new figure and a reused one.\n"
    )
    print(md)
    write_section("report", md)


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"bench took {time.perf_counter() - t0:.1f} s")
