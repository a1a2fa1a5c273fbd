"""Figures of a validation replay: where a joint nears its limits, saturates or trails, where two bodies
come close, how the robot stands; the first failing frame marked on every plot.

Every series is recomputed from the ``ValidationReport``'s replay with the checks' own helpers
(``sim.checks``), so a plot shows exactly what the verdict was computed from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from embody.report.html import MARKER, Figure, clear, marker_x, plot_axes, png_of

POSITION, LIMIT, SIMULATED, SATURATION = "#1f77b4", "#555555", "#ff7f0e", "#f2c14e"
#: series colours with no red in them: red is the first failing frame's alone
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#17becf", "#7f7f7f", "#bcbd22")


@dataclass
class Context:
    """What every figure needs: times, the first failing frame, thresholds."""

    report: object  # sim.validate.ValidationReport
    cfg: object  # embody.robot_settings.ValidationSettings
    t: np.ndarray  # (F,) s
    first_bad: int | None
    _pairs: dict | None = None

    def pairs(self, n_pairs: int = 6) -> dict:
        """The closest body pairs' distances over the commanded poses (computed once: the costly part)."""
        if self._pairs is None:
            from sim.checks.collision import closest_pairs

            rep = self.replay
            self._pairs = closest_pairs(rep.sim.model, rep.commanded_qpos(), rep.sim.floor_geom,
                                        n_pairs=n_pairs)
        return self._pairs

    @property
    def replay(self):
        return self.report.replay

    @property
    def spec(self):
        return self.report.replay.sim.spec


def first_failing_frame(report) -> int | None:
    """The earliest first-bad frame over the failed hard checks (None when the verdict is a pass)."""
    frames = [c.first_bad_frame for c in report.checks
              if c.hard and not c.passed and c.first_bad_frame is not None]
    return min(frames) if frames else None


def context(report) -> Context:
    from sim.validate import thresholds

    t = np.arange(report.n_frames) / report.fps
    return Context(report, thresholds(report.replay.sim.spec), t, first_failing_frame(report))


def _figure(ctx: Context, rows: int, row_height: float = 1.25):
    fig, axes = plot_axes(rows, row_height)
    axes[-1].set_xlabel("time (s)", fontsize=8)
    axes[0].set_xlim(0.0, max(float(ctx.t[-1]), 1e-3) if len(ctx.t) else 1.0)
    return fig, axes


def _mark(ctx: Context, fig, axes) -> dict:
    """Draw the first failing frame on every axis; its pixel column goes on the <figure> for tests."""
    if ctx.first_bad is None:
        return {}
    x = ctx.t[ctx.first_bad]
    for ax in axes:
        ax.axvline(x, color=MARKER, lw=1.6, zorder=10)  # above the legend
    axes[0].annotate(f"first failing frame {ctx.first_bad}", (x, 1.0), xycoords=("data", "axes fraction"),
                     xytext=(3, -10), textcoords="offset points", color=MARKER, fontsize=8)
    return {"first-bad-frame": ctx.first_bad, "marker-x": marker_x(fig, axes[0], x)}


def _spans(ax, mask: np.ndarray, times: np.ndarray, dt: float, **kw) -> int:
    """Shade the runs of True in ``mask`` (one entry per time); returns how many runs."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    for a, b in zip(starts, ends, strict=True):
        ax.axvspan(times[a], times[b - 1] + dt, **kw)
    return len(starts)


def joint_figures(ctx: Context) -> list[Figure]:
    """Per driven joint: position (commanded, simulated, limits, saturation spans) on one axis; speed,
    acceleration and tracking error as shares of their limits on a second (two axes per joint keep the
    page quick to draw: matplotlib's cost is per axis)."""
    from sim.checks import dynamics, tracking
    from sim.validate import servo_timing

    rep, spec, cfg = ctx.replay, ctx.spec, ctx.cfg
    fps = rep.fps
    cmd, got = rep.commanded, rep.achieved
    speed = np.degrees(dynamics.speed(cmd, fps))
    accel = np.degrees(dynamics.accel(cmd, fps))
    _, lag = servo_timing(rep.sim, cfg)
    err = np.degrees(np.abs(got - tracking.delayed(cmd, fps, lag)))
    sat = rep.saturated_joints
    steps_t = np.arange(len(rep.step_frame)) * rep.timestep
    min_steps = max(int(round(float(cfg.saturation_sustained_s) / rep.timestep)), 1) if rep.timestep else 1
    out = []
    fig, ax = _figure(ctx, 2, 1.6)  # one figure, redrawn per joint (same layout; see html.clear)
    for j, name in enumerate(spec.joint_names):
        if name in spec.standing_pose:
            continue
        clear(ax)
        lo, hi = np.degrees(spec.lower[j]), np.degrees(spec.upper[j])
        ax[0].plot(ctx.t, np.degrees(cmd[:, j]), color=POSITION, lw=1.2, label="commanded")
        ax[0].plot(ctx.t, np.degrees(got[:, j]), color=SIMULATED, lw=1.0, ls="--", label="simulated")
        for v in (lo, hi):
            ax[0].axhline(v, color=LIMIT, lw=1.0, ls=":")
        n_sat = 0
        if sat is not None and len(steps_t):
            held = tracking.sustained(sat[:, j], min_steps)
            n_sat = _spans(ax[0], held, steps_t, rep.timestep, color=SATURATION, alpha=0.45, lw=0)
        pad = max(5.0, 0.05 * (hi - lo))
        q = np.degrees(np.concatenate([cmd[:, j], got[:, j]]))
        ax[0].set_ylim(min(lo, q.min()) - pad, max(hi, q.max()) + pad)
        ax[0].set_ylabel("position deg", fontsize=8)
        ax[0].legend(fontsize=7, loc="upper right", ncols=2)
        vmax = np.degrees(spec.max_velocity[j]) * float(cfg.velocity_factor)
        amax = np.degrees(spec.max_acceleration[j]) * float(cfg.acceleration_factor)
        emax = float(cfg.tracking_max_deg)
        shares = (("speed / max velocity", speed[:, j] / vmax, "#2ca02c"),
                  ("acceleration / max acceleration", accel[:, j] / amax, "#9467bd"),
                  ("tracking error / tracking_max", err[:, j] / emax, "#8c564b"))
        top = 1.0
        for label, series, color in shares:
            ax[1].plot(ctx.t, series, color=color, lw=1.0, label=label)
            top = max(top, float(series.max()))
        ax[1].axhline(1.0, color=LIMIT, lw=1.0, ls=":")
        ax[1].set_ylim(0, top * 1.1)
        ax[1].set_ylabel("share of limit", fontsize=8)
        ax[1].legend(fontsize=7, loc="upper right", ncols=3)
        ax[0].set_title(f"{name}: position against its limits (dotted; sustained force saturation shaded); "
                        "speed, acceleration and tracking error as shares of their limits", fontsize=9)
        attrs = {"joint": name, **_mark(ctx, fig, ax)}
        caption = (f"{name}: range [{lo:.0f}, {hi:.0f}] deg, peak speed {speed[:, j].max():.0f} of "
                   f"{vmax:.0f} deg/s, peak acceleration {accel[:, j].max():.0f} of {amax:.0f} deg/s², "
                   f"worst tracking error {err[:, j].max():.2f} of {emax:g} deg, "
                   f"{n_sat} sustained saturation span(s)")
        out.append(Figure(png_of(fig), caption, attrs))
    return out


def distance_figure(ctx: Context, n_pairs: int = 6) -> Figure:
    """The body pairs that come closest, distance over time on the commanded poses (as the check)."""
    pairs = ctx.pairs(n_pairs)
    fig, ax = _figure(ctx, 1, 2.6)
    for ((a, b), dist), color in zip(pairs.items(), PALETTE, strict=False):
        label = f"{a} / {b} (min {dist.min() * 1000:.1f} mm)"
        ax[0].plot(ctx.t, dist * 1000.0, lw=1.0, color=color, label=label)
    tol = float(ctx.cfg.penetration_tolerance_mm)
    ax[0].axhline(0.0, color=LIMIT, lw=1.0)
    ax[0].axhline(-tol, color=LIMIT, lw=1.0, ls=":")
    ax[0].set_ylabel("distance mm", fontsize=8)
    ax[0].set_title("closest body pairs (commanded poses; below the dotted line is a collision)", fontsize=9)
    ax[0].legend(fontsize=7, loc="upper right")
    attrs = _mark(ctx, fig, ax)
    closest = next(iter(pairs.items()), None)
    caption = "no robot body pair can collide" if closest is None else (
        f"closest pair {closest[0][0]} / {closest[0][1]}: {closest[1].min() * 1000:.1f} mm at "
        f"{ctx.t[int(np.argmin(closest[1]))]:.2f} s; penetration tolerance {tol:g} mm")
    return Figure(png_of(fig), caption, attrs)


def balance_figure(ctx: Context) -> Figure | None:
    """Tilt from vertical and which feet are on the floor (floating bases only)."""
    from sim.checks.balance import floor_series

    rep = ctx.replay
    if not rep.sim.floating:
        return None
    m = rep.sim.model
    tilt, touching, _ = floor_series(m, rep.qpos, rep.sim.root_body, rep.sim.floor_geom)
    feet = sorted(touching[0]) if touching else []
    fig, ax = _figure(ctx, 2, 1.5)
    ax[0].plot(ctx.t, tilt, color=POSITION, lw=1.0)
    ax[0].axhline(float(ctx.cfg.tilt_max_deg), color=LIMIT, lw=1.0, ls=":")
    ax[0].set_ylim(0, max(float(ctx.cfg.tilt_max_deg), float(tilt.max())) * 1.1)
    ax[0].set_ylabel("tilt deg", fontsize=8)
    ax[0].set_title("balance: tilt from vertical, feet on the floor", fontsize=9)
    rows = [(m.body(b).name, np.array([b in t for t in touching])) for b in feet]
    rows.append(("any other body", np.array([bool(t - set(feet)) for t in touching])))
    dt = 1.0 / rep.fps
    for i, (label, on) in enumerate(rows):
        color = "#9467bd" if label == "any other body" else POSITION
        _spans(ax[1], on, ctx.t, dt, ymin=(i + 0.15) / len(rows), ymax=(i + 0.85) / len(rows), color=color,
               alpha=0.8, lw=0)
    ax[1].set_ylim(0, len(rows))
    ax[1].set_yticks(np.arange(len(rows)) + 0.5, [r[0] for r in rows], fontsize=7)
    ax[1].set_ylabel("on the floor", fontsize=8)
    attrs = _mark(ctx, fig, ax)
    share = float(np.mean([set(feet) <= t for t in touching])) if touching else 0.0
    caption = (f"tilt max {tilt.max():.2f} deg (limit {ctx.cfg.tilt_max_deg:g}); both feet down on "
               f"{100 * share:.0f} % of frames")
    return Figure(png_of(fig), caption, attrs)
