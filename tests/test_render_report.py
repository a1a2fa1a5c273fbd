"""The report page (`embody validate --html`, `embody retarget --html`): self-contained, opened in headless
Chromium; a failing trajectory's page marks its first bad frame on every plot and shows the robot there."""

from __future__ import annotations

import base64
import io
import re

import numpy as np
import pytest

from embody.cli import main
from embody.report.html import MARKER_RGB
from embody.robot import load_robot
from embody.trajectory import Trajectory, save_trajectory

pytest.importorskip("matplotlib")
FPS = 30.0


def _gl_works() -> bool:
    import mujoco

    try:
        mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 16, 16).close()
        return True
    except Exception:  # noqa: BLE001
        return False


pytestmark = pytest.mark.skipif(not _gl_works(), reason="no offscreen GL (install Mesa EGL or OSMesa)")


def _gesture(spec, n: int) -> np.ndarray:
    t = np.arange(n) / FPS
    q = np.tile(np.array([spec.pose()[name] for name in spec.joint_names]), (n, 1))
    q[:, spec.index("l_sho_pitch")] += np.radians(20) * np.sin(2 * np.pi * 0.5 * t)
    q[:, spec.index("head_pan")] += np.radians(15) * np.sin(2 * np.pi * 0.5 * t)
    return q


@pytest.fixture(scope="module")
def pages(tmp_path_factory):
    """(passing page, failing page, failing trajectory's expected first bad frame), written by the CLI."""
    spec = load_robot("op3")
    d = tmp_path_factory.mktemp("pages")
    good = save_trajectory(Trajectory(spec.joint_names, _gesture(spec, 45), FPS), d / "good.npz")
    q = _gesture(spec, 45)
    # the left arm swung into the torso from frame 12 (collision), the head turned past +90 deg (limits)
    q[:, spec.index("l_sho_roll")] += np.radians(np.clip(np.arange(45) - 12, 0, 30) * 3.0)
    q[:, spec.index("head_pan")] = np.radians(np.arange(45) * 3.0)
    bad = save_trajectory(Trajectory(spec.joint_names, q, FPS), d / "bad.npz")
    assert main(["validate", str(good), "--robot", "op3", "--html", str(d / "good.html")]) == 0
    report = d / "bad.json"
    assert main(["validate", str(bad), "--robot", "op3", "--html", str(d / "bad.html"),
                 "--report", str(report)]) == 1
    import json

    checks = json.loads(report.read_text())["checks"]
    first = min(c["first_bad_frame"] for c in checks.values()
                if c["hard"] and not c["passed"] and c["first_bad_frame"] is not None)
    assert not checks["limits_commanded"]["passed"] and not checks["self_collision"]["passed"]
    return d / "good.html", d / "bad.html", first


def _figures(text: str) -> list[dict]:
    """Each <figure>: its data-* attributes and its decoded PNG."""
    from PIL import Image

    out = []
    for m in re.finditer(r"<figure([^>]*)><img alt=\"[^\"]*\" src=\"data:image/png;base64,([^\"]+)\"", text):
        attrs = dict(re.findall(r'data-([\w-]+)="([^"]*)"', m.group(1)))
        png = np.asarray(Image.open(io.BytesIO(base64.b64decode(m.group(2)))).convert("RGB"))
        out.append({**attrs, "png": png})
    return out


def _marker_pixels(png: np.ndarray, x: int) -> int:
    """Rows in which the columns around ``x`` hold the marker's red (no series on a plot is red)."""
    cols = png[:, max(x - 1, 0) : x + 2].astype(int)
    r, g, b = cols[..., 0], cols[..., 1], cols[..., 2]
    red = (r > MARKER_RGB[0] - 50) & (g < 120) & (b < 120)
    return int(red.any(axis=1).sum())


def _self_contained(text: str) -> None:
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", text), "the page loads something"
    assert "<link" not in text and "@import" not in text


@pytest.mark.parametrize("which", ["good", "bad"])
def test_page_renders_in_headless_chromium(browser, pages, which):
    page = pages[0] if which == "good" else pages[1]
    text = page.read_text()
    _self_contained(text)
    opened = browser.open(page)
    assert opened.console == [], opened.console
    n_figs = len(_figures(text))
    spec = load_robot("op3")
    driven = [n for n in spec.joint_names if n not in spec.standing_pose]
    assert n_figs == len(driven) + 3  # still frame, body-pair distances, balance, one per driven joint
    body = re.search(r"<body[^>]*>", opened.dom).group(0)
    assert f'data-plots="{n_figs}/{n_figs}"' in body  # every figure decoded in the browser
    shot = opened.screenshot
    assert shot.std() > 20 and (shot.reshape(-1, 3) < 100).all(axis=1).mean() > 0.01  # not a blank page
    verdict = re.search(r'id="verdict">([^<]*)<', opened.dom).group(1)
    assert verdict.startswith("PASSED" if which == "good" else "FAILED")


def test_failing_page_marks_the_first_bad_frame_on_every_plot(pages):
    _, bad, first = pages
    figs = _figures(bad.read_text())
    plots = [f for f in figs if "marker-x" in f or "joint" in f]
    assert len(plots) == len(figs) - 1  # every plot but the still frame
    for f in plots:
        assert int(f["first-bad-frame"]) == first
        assert _marker_pixels(f["png"], int(f["marker-x"])) > 40, f.get("joint", "plot")
    still = next(f for f in figs if "frame" in f)
    assert int(still["frame"]) == first and still["png"].std() > 10


def test_passing_page_marks_no_frame(pages):
    good, _, _ = pages
    text = good.read_text()
    assert "first-bad-frame" not in text and "first failing frame" not in text


def test_console_errors_are_caught(browser, tmp_path):
    broken = tmp_path / "broken.html"
    broken.write_text("<html><body><script>console.warn('careful'); undefinedFunction();</script>"
                      "<img src='missing.png'></body></html>")
    console = browser.open(broken, 200, 200).console
    assert any("undefinedFunction" in line for line in console), console  # an uncaught exception
    assert any("careful" in line for line in console), console  # a console call
    assert any("missing.png" in line for line in console), console  # a resource that did not load
    again = browser.open(tmp_path / "broken.html", 200, 200).console
    assert sorted(again) == sorted(console)  # a new tab: nothing left over from the last one


@pytest.fixture(scope="module")
def retargeted_welcome(tmp_path_factory):
    """`embody retarget welcome.bvh --robot op3 --report --html` once for the two pages below:
    (bvh, trajectory, report, page, what the command printed)."""
    import contextlib

    from conftest import shared_path

    bvh = shared_path("genea2023", "welcome.bvh")
    d = tmp_path_factory.mktemp("retarget_page")
    traj, rep, page = d / "t.npz", d / "r.json", d / "rt.html"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["retarget", str(bvh), "--robot", "op3", "-o", str(traj), "--report", str(rep),
                     "--html", str(page)])
    assert code == 0
    return bvh, traj, rep, page, out.getvalue()


def test_retarget_page_draws_hand_directions(browser, retargeted_welcome):
    _, _, _, page, printed = retargeted_welcome
    assert f"page: {page}" in printed
    text = page.read_text()
    _self_contained(text)
    terms = {f.get("term") for f in _figures(text)}
    assert {"l_hand", "r_hand"} <= terms
    opened = browser.open(page)
    assert opened.console == []
    assert re.search(r'data-plots="(\d+)/\1"', opened.dom)


def test_validate_page_takes_a_retarget_report_and_tolerates_extra_keys(tmp_path, retargeted_welcome):
    import json

    bvh, traj, written, _, _ = retargeted_welcome
    data = json.loads(written.read_text())
    data["constraint_costs"] = {"keep_out": {"mean_deg": 0.5}, "velocity": 0.25}  # a key this page predates
    rep = tmp_path / "r.json"
    rep.write_text(json.dumps(data))
    page = tmp_path / "v.html"
    code = main(["validate", str(traj), "--robot", "op3", "--html", str(page), "--retarget-report", str(rep),
                 "--motion", str(bvh)])
    assert code in (0, 1)
    text = page.read_text()
    assert "Retargeting:" in text and "constraint_costs.keep_out.mean_deg" in text
    assert {"l_hand", "r_hand"} <= {f.get("term") for f in _figures(text)}


@pytest.mark.parametrize("args, message", [
    (["--retarget-report", "r.json"], "--retarget-report and --motion need --html"),
    (["--html", "p.html", "--retarget-report", "missing.json"], "missing.json: no such retarget report"),
])
def test_bad_page_options_exit_2(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    spec = load_robot("poppy_torso")
    traj = save_trajectory(Trajectory(spec.joint_names, np.tile(spec.rest, (4, 1)), FPS), tmp_path / "t.npz")
    assert main(["validate", str(traj), "--robot", "poppy_torso", *args]) == 2
    assert f"error: {message}" in capsys.readouterr().err


def test_perform_writes_the_page_even_when_validation_fails(tmp_path_factory, tmp_path, capsys):
    pytest.importorskip("torch")
    pytest.importorskip("transformers")
    from serve_toy import cached_checkpoint, speech_clip, strict_robot

    paths = cached_checkpoint(tmp_path_factory)
    wav, tsv = speech_clip(tmp_path, 1.0)
    page = tmp_path / "perform.html"
    code = main(["perform", str(wav), "--transcript", str(tsv), "--robot", str(strict_robot(tmp_path)),
                 "--checkpoint", str(paths["calm"]), "--device", "cpu", "--audio-model",
                 str(paths["audio_model"]), "--text-model", str(paths["text_model"]), "--sampler", "ddim",
                 "--steps", "2", "--no-audio", "--html", str(page)])
    assert code == 1 and f"page: {page}" in capsys.readouterr().err
    text = page.read_text()
    _self_contained(text)
    assert "FAILED: op3" in text and "Retargeting:" in text
    assert any("first-bad-frame" in f for f in _figures(text))


def test_a_cleared_figure_draws_what_a_new_one_draws():
    """The page redraws one figure per joint (html.clear): what it draws second must be what a new figure
    draws, so nothing of the first joint (a line, a span, an annotation, a legend, a y range) is left."""
    import matplotlib

    matplotlib.use("Agg")
    from embody.report.html import clear, plot_axes, png_of

    def draw(ax, k: float) -> None:
        t = np.linspace(0, 2, 60)
        ax[0].plot(t, k * np.sin(3 * t), label=f"series {k}")
        ax[0].axvspan(0.2 * k, 0.3 * k, color="#f2c14e")
        ax[0].annotate(f"note {k}", (0.5 * k, 0.0), color="#dc0000")
        if k > 1.5:
            ax[0].legend(loc="upper right")
        ax[0].set_title(f"title {k}")
        ax[1].plot(t, k * t ** 2)  # autoscaled: the range must follow the new data

    fresh, ax = plot_axes(2, 1.5)
    draw(ax, 1.0)
    expected = png_of(fresh)
    reused, ax = plot_axes(2, 1.5)
    draw(ax, 2.0)  # larger ranges, a legend
    first = png_of(reused)
    clear(ax)
    draw(ax, 1.0)
    assert first != expected and png_of(reused) == expected
