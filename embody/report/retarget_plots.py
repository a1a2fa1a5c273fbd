"""Figures of a retarget report: human against robot hand direction over time per arm, each term's error,
and what the limits cost.

The report (``retarget_motion``'s JSON) holds per-term statistics before the limits (the per-frame IK
optimum inside the joint ranges) and after them (the trajectory written: speed, acceleration, braking,
smoothing), so "after minus before" is what the dynamic limits cost. The per-frame directions are not
in the report; with the source motion and the trajectory they are recomputed by the retargeter's own
code (``retarget.pipeline``, ``retarget.report.achieved``). Keys this page does not know (the report
grows) are listed in a table rather than dropped.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from embody.report import html
from embody.report.html import Figure, clear, plot_axes, png_of

KNOWN_KEYS = {"robot", "source", "skeleton", "frames", "fps", "resampled_from_fps", "smoothing", "playback",
              "solved_joints", "notes", "terms", "limits", "jerk"}
AXES = ("x", "y", "z")
HUMAN, ROBOT = "#ff7f0e", "#1f77b4"


def hand_series(report: dict, motion, trajectory, spec) -> dict[str, dict[str, np.ndarray]]:
    """Per reach/direction term: ``human`` and ``robot`` (T, 3) vectors in the robot's frame body (reach:
    fraction of the chain length; direction: unit), and ``error_deg`` (T,)."""
    from retarget.pipeline import motion_targets, prepare
    from retarget.report import achieved

    rate = float(spec.rate_hz)
    if abs(motion.fps - rate) > 1e-6:
        motion = motion.resample(rate)
    playback = report.get("playback") or {}
    prep = prepare(spec, motion.skeleton, report.get("skeleton"), profile=playback.get("profile"),
                   amplitude=playback.get("amplitude"))
    targets = motion_targets(prep, motion)
    q = np.stack([trajectory.column(n) for n in prep.mapping.joints], axis=1)
    n = min(len(q), len(targets))
    got = achieved(prep.solver, q[:n])
    out = {}
    for k, term in enumerate(prep.mapping.terms):
        if term.kind not in ("reach", "direction"):
            continue
        h, r = targets[:n, k, 0], got[:, k, 0]
        cos = (h * r).sum(1) / np.maximum(np.linalg.norm(h, axis=1) * np.linalg.norm(r, axis=1), 1e-12)
        out[term.name] = {"human": h, "robot": r, "error_deg": np.degrees(np.arccos(np.clip(cos, -1, 1)))}
    return out


def direction_figures(series: dict[str, dict[str, np.ndarray]], fps: float) -> list[Figure]:
    """One figure per term, all drawn on one matplotlib figure (same layout; see ``html.clear``)."""
    fig, ax = plot_axes(2, 1.5, height_ratios=[2, 1])
    out = []
    for name, s in series.items():
        clear(ax)
        out.append(_direction_figure(fig, ax, name, s, fps))
    return out


def _direction_figure(fig, ax, name: str, series: dict[str, np.ndarray], fps: float) -> Figure:
    """Human and robot vector per axis, and the angle between them, drawn on the cleared ``ax``."""
    h, r, err = series["human"], series["robot"], series["error_deg"]
    t = np.arange(len(err)) / fps
    for i, (axis, color) in enumerate(zip(AXES, ("#1f77b4", "#2ca02c", "#9467bd"), strict=True)):
        ax[0].plot(t, h[:, i], color=color, lw=1.0, ls="--")
        ax[0].plot(t, r[:, i], color=color, lw=1.2, label=axis)
    ax[0].set_title(f"{name}: human (dashed) and robot (solid) vector in the robot frame body's axes",
                    fontsize=9)
    ax[0].legend(fontsize=7, loc="upper right", ncols=3)
    ax[1].plot(t, err, color="#d62728", lw=1.0)
    ax[1].set_ylabel("error deg", fontsize=8)
    ax[1].set_xlabel("time (s)", fontsize=8)
    caption = (f"{name}: direction error mean {err.mean():.1f} deg, p95 {np.percentile(err, 95):.1f} deg, "
               f"max {err.max():.1f} deg at {t[int(np.argmax(err))]:.2f} s")
    return Figure(png_of(fig), caption, {"term": name})


def cost_figure(terms: dict[str, Any]) -> Figure | None:
    """Mean and p95 error per term and metric, before and after the limits."""
    bars = []  # (label, before mean, after mean, before p95, after p95)
    for name, term in terms.items():
        before, after = term.get("before_limits") or {}, term.get("after_limits") or {}
        for metric, stats in after.items():
            b = before.get(metric) or {}
            if metric.endswith("_deg") and isinstance(stats, dict) and "mean" in stats:
                label = f"{name}\n{metric.removesuffix('_deg').replace('_', ' ')}"
                bars.append((label, b.get("mean", np.nan), stats["mean"], b.get("p95", np.nan),
                             stats.get("p95", np.nan)))
    if not bars:
        return None
    fig, (ax,) = plot_axes(1, 2.1)
    fig.subplots_adjust(bottom=0.25)
    x = np.arange(len(bars))
    w = 0.2
    ax.bar(x - 1.5 * w, [b[1] for b in bars], w, color="#aec7e8", label="mean, joint ranges only")
    ax.bar(x - 0.5 * w, [b[2] for b in bars], w, color="#1f77b4", label="mean, after all limits")
    ax.bar(x + 0.5 * w, [b[3] for b in bars], w, color="#ffbb78", label="p95, joint ranges only")
    ax.bar(x + 1.5 * w, [b[4] for b in bars], w, color="#ff7f0e", label="p95, after all limits")
    ax.set_xticks(x, [b[0] for b in bars], fontsize=7)
    ax.set_ylabel("deg", fontsize=8)
    ax.tick_params(labelsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=7, ncols=2)
    ax.set_title("what each term misses, and what the speed/acceleration limits add", fontsize=9)
    return Figure(png_of(fig), "per term: error inside the joint ranges (IK optimum) and in the trajectory "
                               "written (after the velocity, acceleration and braking limits)")


def limits_figure(limits: dict[str, Any]) -> Figure | None:
    per_joint = limits.get("per_joint") or {}
    if not per_joint:
        return None
    names = list(per_joint)
    fig, (ax,) = plot_axes(1, 2.0)
    fig.subplots_adjust(bottom=0.25)
    x = np.arange(len(names))
    ax.bar(x - 0.2, [100 * float(per_joint[n].get("on_position_limit", 0)) for n in names], 0.4,
           color="#7f7f7f", label="frames on a position limit")
    ax.bar(x + 0.2, [100 * float(per_joint[n].get("limiter_active", 0)) for n in names], 0.4,
           color="#d62728", label="frames the speed/acceleration limiter changed")
    ax.set_xticks(x, names, fontsize=7, rotation=30)
    ax.set_ylabel("% of frames", fontsize=8)
    ax.set_ylim(0, 105)
    ax.tick_params(labelsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=7)
    return Figure(png_of(fig), "per retargeted joint: how often a limit shaped the motion")


def _flatten(prefix: str, value: Any, rows: list[list[str]]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, rows)
    elif isinstance(value, float):
        rows.append([prefix, f"{value:.4g}"])
    else:
        text = str(value)
        rows.append([prefix, text if len(text) <= 120 else text[:117] + "..."])


def retarget_sections(report: dict, *, motion=None, trajectory=None, spec=None) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    from retarget.api import describe_playback

    source, robot = html.esc(report.get("source", "?")), html.esc(report.get("robot", "?"))
    out = [f"<h2>Retargeting: {source} to {robot}</h2>"]
    if report.get("playback"):
        out.append(f"<p>played with {html.esc(describe_playback(report['playback']))}</p>")
    if motion is not None and trajectory is not None and spec is not None:
        try:
            series = hand_series(report, motion, trajectory, spec)
        except Exception as exc:  # noqa: BLE001  (a report from another motion: say so, draw the rest)
            out.append(f"<p>per-frame directions not drawn: {html.esc(exc)}</p>")
            series = {}
        out += [html.figure(f) for f in direction_figures(series, float(spec.rate_hz))]
    rows = []
    for name, term in (report.get("terms") or {}).items():
        for metric, after in (term.get("after_limits") or {}).items():
            before = (term.get("before_limits") or {}).get(metric, {})
            rows.append([name, term.get("kind", ""), term.get("weight", ""), metric,
                         *(f"{before.get(s, float('nan')):.3g}" for s in ("mean", "p95", "max")),
                         *(f"{after.get(s, float('nan')):.3g}" for s in ("mean", "p95", "max")),
                         f"{after.get('mean', 0.0) - before.get('mean', 0.0):+.3g}"])
    if rows:
        out.append(html.table(["term", "kind", "weight", "metric", "ranges mean", "ranges p95", "ranges max",
                               "written mean", "written p95", "written max", "limits cost (mean)"], rows))
    for fig in (cost_figure(report.get("terms") or {}), limits_figure(report.get("limits") or {})):
        if fig is not None:
            out.append(html.figure(fig))
    lim = report.get("limits") or {}
    summary = [[k, f"{v:.3g}"] for k, v in lim.items() if isinstance(v, int | float)]
    if summary:
        out.append(html.table(["limits", "value"], summary))
    extra: list[list[str]] = []
    for key in sorted(set(report) - KNOWN_KEYS):
        _flatten(key, report[key], extra)
    _flatten("jerk", report.get("jerk") or {}, extra)
    if extra:
        out += ["<p>Further figures in the report:</p>", html.table(["key", "value"], extra)]
    return out
