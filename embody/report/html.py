"""One self-contained HTML file: figures inlined as PNG data URIs, tables, no external resource.

The page loads nothing from anywhere (no CDN, no font, no script source); its one inline script only
records, on ``<body data-plots=...>``, how many figures decoded, so a headless browser's DOM dump says
whether every plot rendered.
"""

from __future__ import annotations

import base64
import html
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

MARKER_RGB = (220, 0, 0)  # the first failing frame's line on every plot (tests look for this colour)
MARKER = "#dc0000"

STYLE = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 1100px; color: #222; background: #fafafa; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
td, th { border: 1px solid #ccc; padding: 3px 8px; text-align: left; }
th { background: #eee; } .pass { color: #1a7f37; } .fail { color: #dc0000; font-weight: bold; }
.warn { color: #b35900; } .verdict { font-size: 1.3em; padding: 0.4em 0.8em; display: inline-block; }
.verdict.pass { background: #dff5e3; } .verdict.fail { background: #fde2e2; }
figure { margin: 0.8em 0; } figcaption { font-size: 0.85em; color: #555; }
img { max-width: 100%; height: auto; background: #fff; }
"""

CHECK_SCRIPT = """
window.addEventListener('load', function () {
  var imgs = document.querySelectorAll('img');
  var ok = 0;
  imgs.forEach(function (im) { if (im.complete && im.naturalWidth > 0) { ok += 1; } });
  document.body.setAttribute('data-plots', ok + '/' + imgs.length);
});
"""


@dataclass
class Figure:
    """A PNG figure and what tests and readers need to know about it."""

    png: bytes
    caption: str
    attrs: dict[str, Any] = field(default_factory=dict)  # data-* attributes on the <figure>


def png_of(fig) -> bytes:
    """A matplotlib figure as PNG bytes (at the figure's dpi, no tight crop: pixel = display coordinate)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=fig.dpi)
    return buf.getvalue()


def png_of_rgb(rgb: np.ndarray) -> bytes:
    """An (H, W, 3) uint8 image as PNG bytes."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb)).save(buf, format="PNG")
    return buf.getvalue()


def plot_axes(rows: int, row_height: float, *, height_ratios: list[float] | None = None,
              bottom_labels: bool = True):
    """A 9-inch-wide figure of ``rows`` axes sharing x, with fixed margins (a layout engine would cost
    more than the drawing, and would move the axes after ``marker_x``). Titles sit at the top of their
    axes (``axes.titley``): with the tick labels below, matplotlib's automatic title placement measures
    every tick label on each draw to arrive at the same place."""
    import matplotlib
    from matplotlib.figure import Figure as MplFigure

    height = 0.75 + rows * row_height
    fig = MplFigure(figsize=(9.0, height), dpi=80)
    with matplotlib.rc_context({"axes.titley": 1.0}):
        axes = fig.subplots(rows, 1, sharex=True, squeeze=False, height_ratios=height_ratios)[:, 0]
    fig.subplots_adjust(left=0.08, right=0.985, top=1 - 0.3 / height,
                        bottom=(0.45 if bottom_labels else 0.3) / height, hspace=0.18)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
    return fig, axes


def clear(axes) -> None:
    """Take every series, span, annotation and legend off ``axes`` so the same figure draws the next joint
    (or term): a figure drawn again keeps its axes and tick objects instead of building them anew (a few
    per cent of the page; most of a figure's CPU is FreeType rasterising its text, bench/bench_report.py).
    Limits set with ``set_*lim`` stay; autoscaled ones follow the new data."""
    for ax in axes:
        for artist in [*ax.lines, *ax.patches, *ax.collections, *ax.texts]:
            artist.remove()
        if ax.get_legend() is not None:
            ax.get_legend().remove()
        ax.relim()
        ax.set_prop_cycle(None)  # the next series' default colours start again


def marker_x(fig, ax, x: float) -> int:
    """Pixel column (from the left of the PNG) of data x on ``ax`` (its x limits set, fixed margins)."""
    return int(round(ax.transData.transform((x, 0.0))[0]))


def esc(value: Any) -> str:
    return html.escape(str(value), quote=True)


def table(header: list[str], rows: list[list[Any]], classes: list[str] | None = None) -> str:
    out = ["<table><tr>" + "".join(f"<th>{esc(h)}</th>" for h in header) + "</tr>"]
    for i, row in enumerate(rows):
        cls = f' class="{esc(classes[i])}"' if classes and classes[i] else ""
        out.append(f"<tr{cls}>" + "".join(f"<td>{esc(c)}</td>" for c in row) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def figure(f: Figure) -> str:
    attrs = "".join(f' data-{esc(k)}="{esc(v)}"' for k, v in f.attrs.items())
    uri = "data:image/png;base64," + base64.b64encode(f.png).decode("ascii")
    return (f'<figure{attrs}><img alt="{esc(f.caption)}" src="{uri}">'
            f"<figcaption>{esc(f.caption)}</figcaption></figure>")


def page(title: str, sections: list[str]) -> str:
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{esc(title)}</title><style>{STYLE}</style></head>\n<body>\n"
            + "\n".join(sections) + f"\n<script>{CHECK_SCRIPT}</script>\n</body></html>\n")


def write(path: str | Path, text: str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path
