"""The review page of `embody prepare` (embody.data.review) and the take exclusion it serves."""

from __future__ import annotations

import json
import re

import pytest
from genea_layout import build_genea

from embody.cli import main
from embody.data.review import events


def _prepare(src, out, *extra: str) -> None:
    assert main(["prepare", "genea2023", str(src), str(out), "--workers", "1", "--quiet", *extra]) == 0


def test_events_group_neighbouring_frames():
    assert events([40, 41, 43, 90, 7]) == [[7], [40, 41, 43], [90]]
    assert events([]) == []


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
