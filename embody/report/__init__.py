"""The report page: a validation (and retarget) report as one self-contained HTML file of pictures.

``write_page(path, validation, retarget=..., motion=..., trajectory=...)`` is what ``embody validate
--html``, ``embody perform --html``, ``embody retarget --html`` and ``embody demo`` call. matplotlib
(Agg, no display) draws; the page embeds PNGs as data URIs, so it opens with no network access.
"""

from __future__ import annotations

from pathlib import Path

from embody.report import html


def validation_sections(report, still_size: tuple[int, int] = (640, 360), look: str = "auto") -> list[str]:
    """Verdict table, the still frame at the first failing (or closest-approach) frame, per-joint
    figures, body-pair distances and balance."""
    import matplotlib

    matplotlib.use("Agg")
    from embody.report import validation_plots as vp
    from sim.validate import TABLE_HEADER, table_rows, verdict_line

    ctx = vp.context(report)
    rows = table_rows(report)
    classes = [{"pass": "pass", "FAIL": "fail", "warn": "warn"}[r[-1]] for r in rows]
    verdict_cls = "pass" if report.passed else "fail"
    out = [f'<h2>Validation in MuJoCo: {html.esc(report.source)} on {html.esc(report.robot)}</h2>',
           f'<p class="verdict {verdict_cls}" id="verdict">{html.esc(verdict_line(report))}</p>',
           html.table(list(TABLE_HEADER), [list(r) for r in rows], classes)]
    figs = vp.joint_figures(ctx)
    dist = vp.distance_figure(ctx)
    bal = vp.balance_figure(ctx)
    still = _still(ctx, still_size, look)
    if still is not None:
        out += ["<h3>The robot at that instant</h3>", html.figure(still)]
    out.append("<h3>Closest body pairs</h3>")
    out.append(html.figure(dist))
    if bal is not None:
        out += ["<h3>Balance</h3>", html.figure(bal)]
    out.append("<h3>Joints</h3>")
    out += [html.figure(f) for f in figs]
    held = _held_rows(ctx)
    if held:
        out += ["<p>Joints held at the standing pose (not plotted; the held_joints check compares the file "
                "with this pose):</p>", html.table(["joint", "standing pose deg"], held)]
    return out


def _still(ctx, size: tuple[int, int], look: str = "auto") -> html.Figure | None:
    """Offscreen render at the first failing frame; a passing run shows its closest approach."""
    import numpy as np

    from sim import render

    rep = ctx.replay
    if ctx.first_bad is not None:
        k, why = ctx.first_bad, f"first failing frame {ctx.first_bad} ({ctx.t[ctx.first_bad]:.2f} s)"
    else:
        pairs = ctx.pairs()
        k = int(np.argmin(next(iter(pairs.values())))) if pairs else 0
        why = f"frame {k} ({ctx.t[k]:.2f} s), where two bodies come closest; every check passed"
    try:
        rgb = render.still(rep, k, *size, look=look)
    except render.RenderError as exc:
        return html.Figure(html.png_of_rgb(np.full((8, 8, 3), 255, np.uint8)), f"no still frame: {exc}")
    return html.Figure(html.png_of_rgb(rgb), f"the simulated robot at {why}", {"frame": k})


def _held_rows(ctx) -> list[list[str]]:
    import numpy as np

    spec = ctx.spec
    rows = []
    for name in spec.joint_names:
        if name in spec.standing_pose:
            stand = spec.standing_pose[name]
            rows.append([name, f"{np.degrees(stand):.1f}"])
    return rows


def write_page(path: str | Path, validation=None, *, retarget: dict | None = None, motion=None,
               trajectory=None, spec=None, title: str | None = None, look: str = "auto") -> Path:
    """Write the page: the validation sections when a ``ValidationReport`` (with its replay) is given,
    the retarget sections when a retarget report is (its per-frame curves need ``motion``,
    ``trajectory`` and ``spec`` too). ``look`` is the still frame's (``sim.render``)."""
    sections = [f"<h1>{html.esc(title or 'embody report')}</h1>"]
    if validation is not None:
        sections += validation_sections(validation, look=look)
    if retarget is not None:
        from embody.report.retarget_plots import retarget_sections

        sections += retarget_sections(retarget, motion=motion, trajectory=trajectory, spec=spec)
    return html.write(path, html.page(title or "embody report", sections))
