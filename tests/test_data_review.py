"""The review page of `embody prepare` (embody.data.review) and the take exclusion it serves."""

from __future__ import annotations

import io
import json
import re

import numpy as np
import pytest
from genea_layout import build_genea

from embody.cli import main
from embody.data import review
from embody.data.review import events


def _prepare(src, out, *extra: str) -> None:
    assert main(["prepare", "genea2023", str(src), str(out), "--workers", "1", "--quiet", *extra]) == 0


def test_events_group_neighbouring_frames():
    assert events([40, 41, 43, 90, 7]) == [[7], [40, 41, 43], [90]]
    assert events([]) == []


def _pixels(fig) -> np.ndarray:
    from PIL import Image

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=144, bbox_inches="tight")
    return np.asarray(Image.open(buf))


def test_the_skeleton_strip_draws_what_one_line_per_bone_drew(monkeypatch):
    # the bones are one LineCollection per panel: the same picture as one Axes.plot per bone (caps, joins)
    rng = np.random.default_rng(3)
    parents = [-1, 0, 1, 2, 1, 4, 1, 6, 0, 8, 0, 10]
    positions = np.cumsum(rng.normal(0, 0.1, (6, len(parents), 3)), axis=1)
    shown, flagged = [1, 2, 3, 4], {2, 3}
    figs = []
    monkeypatch.setattr(review, "_svg", lambda fig: figs.append(fig) or "<svg/>")
    review._strip_figure(positions, parents, 3, shown, flagged)
    (fig,) = figs
    for ax, f in zip(fig.axes, shown, strict=True):  # the reference: what the page drew before, in order
        (bones,), (joint,) = ax.collections, ax.lines
        bones.remove()
        joint.remove()
        for j, parent in enumerate(parents):
            if parent >= 0:
                ax.plot([positions[f, parent, 0], positions[f, j, 0]],
                        [positions[f, parent, 1], positions[f, j, 1]], color="#333", lw=0.8)
        ax.add_line(joint)
    figs.clear()
    review._strip_figure(positions, parents, 3, shown, flagged)
    assert all(len(ax.collections) == 1 for ax in figs[0].axes)
    assert np.array_equal(_pixels(figs[0]), _pixels(fig))


@pytest.fixture(scope="module")
def interlocutor_pop(tmp_path_factory):
    src = tmp_path_factory.mktemp("src")
    lay = build_genea(src, n_takes=2, seconds=4.0, splits=("trn",), pop_frame=70, pop_role="interloctr")
    out = tmp_path_factory.mktemp("out")
    _prepare(lay.root, out, "--no-features")
    return lay, out


def test_interlocutor_pop_is_proposed_and_on_the_review_page(interlocutor_pop):
    lay, out = interlocutor_pop
    stem, frame = lay.pop
    assert stem.endswith("_interloctr")
    report = json.loads((out / "cleaning_report.json").read_text())
    assert set(report["flagged"]) == {stem} and report["flagged"][stem][0] == frame
    assert f"{stem}  # frames {frame}" in (out / "exclude.txt").read_text()
    page = (out / "review.html").read_text()
    assert f'<section id="{stem}">' in page and f"frames {frame}" in page.replace("frame ", "frames ")
    assert page.count("<svg") == 2  # the speed curve and the skeleton strip of the one event
    assert "spike threshold" in page
    # self-contained: nothing is fetched (no scripts, links or external references)
    assert not re.search(r"<script|<link|<img|https?://(?!www\.w3\.org/)", page)


def test_no_planted_pop_flags_no_take(tmp_path):
    # 300-frame cuts of the TWH samples: the old detector flagged every one at its last frame
    lay = build_genea(tmp_path / "src", n_takes=2, seconds=10.0, splits=("trn", "val"), pop_frame=None)
    _prepare(lay.root, tmp_path / "out", "--no-features")
    report = json.loads((tmp_path / "out" / "cleaning_report.json").read_text())
    assert len(report["checked"]) == 8 and report["flagged"] == {}
    excl = (tmp_path / "out" / "exclude.txt").read_text()
    assert all(line.startswith("#") for line in excl.splitlines())
    assert "No take was flagged" in (tmp_path / "out" / "review.html").read_text()


def test_review_page_opens_in_headless_chromium(browser, interlocutor_pop):
    lay, out = interlocutor_pop
    opened = browser.open(out / "review.html", 900, 700)
    # the browser parsed the page and built the figures: both inline SVGs with their drawn paths
    assert f'<section id="{lay.pop[0]}">' in opened.dom
    assert opened.dom.count("<svg") == 2 and opened.dom.count("<path") > 20
    assert opened.console == [], opened.console
    shot = opened.screenshot
    assert shot.shape == (700, 900, 3) and len(opened.png) > 5000 and shot.std() > 10  # not a blank page
