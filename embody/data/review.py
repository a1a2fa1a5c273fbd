"""``OUT/review.html``: the flagged takes of ``embody prepare``, laid out for a manual check.

Why: the paper's authors looked at every take the pop detector flagged and removed 17 files by hand.
This page makes that check take minutes: per flagged take and per event (a run of flagged frames), the
joint's speed around it with the spike threshold the detector used (``mocap_cleaning``), and a strip
of the skeleton drawn at the frames around it, front view, with the flagged joint marked. The
researcher then edits ``exclude.txt`` (delete a line to keep a take) and reruns ``embody prepare``.

Self-contained on purpose (a cluster login node has no network and often no X): the figures are inline
SVG drawn by matplotlib, there is no script and nothing is fetched.
"""

from __future__ import annotations

import html
import io
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from embody.data.mocap_cleaning import HampelSettings, hampel_threshold, joint_speeds

CONTEXT_FRAMES = 45  # speed curve: 1.5 s each side of an event at 30 fps
STRIP_FRAMES = 2  # skeleton strip: this many frames each side of an event
MAX_EVENTS = 6  # per take; the rest are counted, the frames are all in cleaning_report.json


@dataclass(frozen=True)
class FlaggedTake:
    """One BVH with flags: its take stem, file and ``{joint: flagged frames}`` from the cleaning report."""

    stem: str
    bvh: Path
    joints: Mapping[str, Sequence[int]]


def events(frames: Sequence[int], gap: int = 3) -> list[list[int]]:
    """Flagged frames grouped into events: frames at most ``gap`` apart belong to one pop."""
    out: list[list[int]] = []
    for f in sorted(frames):
        if out and f - out[-1][-1] <= gap:
            out[-1].append(f)
        else:
            out.append([f])
    return out


def _svg(fig) -> str:
    buf = io.StringIO()
    fig.savefig(buf, format="svg", bbox_inches="tight")
    text = buf.getvalue()
    text = re.sub(r"<metadata>.*?</metadata>", "", text, flags=re.S)  # matplotlib's RDF credits
    return text[text.index("<svg") :]  # inline: drop the XML prolog and DOCTYPE


def _speed_figure(speed, med, threshold, frames, lo, hi, fps, joint) -> str:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.2, 1.9), dpi=72)
    ax = fig.add_subplot()
    x = np.arange(lo, hi)
    ax.plot(x, speed[lo:hi], color="#1f4e9a", lw=1.2, label=f"{joint} speed")
    ax.plot(x, (med + threshold)[lo:hi], color="#c0392b", lw=1.0, ls="--", label="spike threshold")
    ax.plot(frames, speed[frames], "o", color="#c0392b", ms=4, label="flagged")
    ax.set_xlabel(f"frame ({fps:g} fps)")
    ax.set_ylabel("m/s")
    ax.legend(loc="upper right", fontsize=7, frameon=False)
    ax.tick_params(labelsize=7)
    return _svg(fig)


def _strip_figure(positions, parents, joint_index, shown, flagged) -> str:
    """Stick figures (front view: x right, y up) of the ``shown`` frames, one panel each."""
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    fig = Figure(figsize=(0.95 * len(shown), 1.9), dpi=72)
    axes = fig.subplots(1, len(shown), squeeze=False)[0]
    centre = positions[shown][:, :, :2].reshape(-1, 2)
    lo, hi = centre.min(axis=0), centre.max(axis=0)
    pad = 0.05 * float(np.max(hi - lo) + 1e-6)
    child = np.array([j for j, parent in enumerate(parents) if parent >= 0], dtype=int)
    parent_of = np.asarray(parents, dtype=int)[child]
    for ax, f in zip(axes, shown, strict=True):
        p = positions[f]
        # the bones as one collection, drawn as one line per bone was (same caps, joins and order):
        # one artist instead of one Line2D per bone, the same pixels
        bones = np.stack([p[parent_of, :2], p[child, :2]], axis=1)
        ax.add_collection(LineCollection(bones, colors="#333", linewidths=0.8, capstyle="projecting",
                                         joinstyle="round", zorder=2), autolim=False)
        colour = "#c0392b" if f in flagged else "#1f4e9a"
        ax.plot(p[joint_index, 0], p[joint_index, 1], "o", color=colour, ms=4)
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(str(f), fontsize=7, color=colour)
    return _svg(fig)


def _take_section(take: FlaggedTake, settings: HampelSettings) -> str:
    from embody.motion import forward_kinematics, read_bvh

    motion = read_bvh(take.bvh)
    positions, _ = forward_kinematics(motion)
    names, parents = motion.skeleton.names, motion.skeleton.parents
    parts = [f'<section id="{html.escape(take.stem)}"><h2>{html.escape(take.stem)}</h2>']
    parts.append(f"<p class=src>{html.escape(str(take.bvh))}, {motion.n_frames} frames</p>")
    for joint, frames in sorted(take.joints.items()):
        j = names.index(joint)
        speed = joint_speeds(positions[:, [j]], motion.fps)[:, 0]
        med, threshold = hampel_threshold(speed, settings)
        evs = events(frames)
        for ev in evs[:MAX_EVENTS]:
            lo = max(0, ev[0] - CONTEXT_FRAMES)
            hi = min(motion.n_frames, ev[-1] + CONTEXT_FRAMES + 1)
            shown = list(range(max(0, ev[0] - STRIP_FRAMES), min(motion.n_frames, ev[-1] + STRIP_FRAMES + 1)))
            peak = float(np.max(speed[ev]))
            parts.append(
                f"<div class=event><h3>{html.escape(joint)}, frame{'s' if len(ev) > 1 else ''} "
                f"{', '.join(map(str, ev))}: {peak:.2f} m/s</h3>"
                f"{_speed_figure(speed, med, threshold, ev, lo, hi, motion.fps, joint)}"
                f"{_strip_figure(positions, parents, j, shown, set(ev))}</div>"
            )
        if len(evs) > MAX_EVENTS:
            parts.append(f"<p>... and {len(evs) - MAX_EVENTS} more event(s) of {html.escape(joint)}</p>")
    parts.append("</section>")
    return "\n".join(parts)


_STYLE = """body{font-family:sans-serif;margin:1.5em;max-width:70em}
h2{font-size:1.1em;margin-top:1.6em;border-top:1px solid #ccc;padding-top:.6em}
h3{font-size:.9em;margin:.8em 0 .2em}.src{color:#666;font-size:.8em}
.event{display:flex;flex-wrap:wrap;align-items:flex-end;gap:1em}.event h3{flex-basis:100%}
code{background:#f3f3f3;padding:0 .2em}"""


def write_review(
    path: str | Path,
    takes: Sequence[FlaggedTake],
    settings: HampelSettings | None = None,
    problems: Mapping[str, str] | None = None,
) -> Path:
    """Write the review page for ``takes``; ``problems`` maps a stem to why it could not be drawn."""
    path = Path(path)
    settings = settings or HampelSettings()
    problems = dict(problems or {})
    body = []
    for take in sorted(takes, key=lambda t: t.stem):
        try:
            body.append(_take_section(take, settings))
        except (OSError, ValueError) as exc:  # the BVH changed or vanished since it was checked
            problems[take.stem] = f"{type(exc).__name__}: {exc}"
    intro = (
        f"<p>{len(takes)} take file(s) flagged by the pop detector (speed more than "
        f"{settings.n_sigmas:g} robust standard deviations, and at least {settings.min_deviation:g} m/s, "
        f"above the median of a {2 * settings.half_window + 1}-frame window). Each is proposed in "
        "<code>exclude.txt</code>. A pop is a spike that jumps away from the motion and back; a fast but "
        "smooth stroke is not one. To keep a take, delete its line from <code>exclude.txt</code> and "
        "rerun <code>embody prepare</code>.</p>"
        if takes
        else "<p>No take was flagged by the pop detector.</p>"
    )
    notes = "".join(
        f"<p>{html.escape(s)}: not drawn ({html.escape(r)})</p>" for s, r in sorted(problems.items())
    )
    page = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>embody prepare: flagged takes</title><style>{_STYLE}</style></head>\n"
        f"<body><h1>Flagged takes</h1>{intro}{notes}\n" + "\n".join(body) + "\n</body></html>\n"
    )
    path.write_text(page, encoding="utf-8")
    return path
