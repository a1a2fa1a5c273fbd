"""With Menagerie's OP3 installed (the `menagerie` extra, or MENAGERIE_ROOT), the same render command draws
the OP3's own meshes on the project's kinematics; skips cleanly without them."""

from __future__ import annotations

import numpy as np
import pytest

from embody.cli import main
from embody.robot import load_robot
from embody.trajectory import Trajectory, save_trajectory
from sim import render
from sim.validate import validate


@pytest.fixture(scope="module")
def replay():
    spec = load_robot("op3")
    q = np.tile(np.array([spec.pose()[n] for n in spec.joint_names]), (6, 1))
    q[:, spec.index("l_sho_pitch")] += np.linspace(0, -1.0, 6)
    rep = validate(spec, Trajectory(spec.joint_names, q, 30.0)).replay
    if render.visual_source(rep) is None:
        pytest.skip("Menagerie's OP3 is not installed (`pip install 'embody[menagerie]'` or MENAGERIE_ROOT)")
    return rep


def test_meshes_ride_on_the_projects_kinematics(replay):
    model, meshes = render._visual_model(replay, "auto")
    assert meshes and model.nq == replay.sim.model.nq and model.nbody == replay.sim.model.nbody
    visual = [g for g in range(model.ngeom) if model.geom_group[g] == 2 and model.geom_contype[g] == 0]
    assert len(visual) >= 20  # every OP3 link has its mesh
    assert all(model.geom_conaffinity[g] == 0 for g in visual)  # for the eye only: no contacts
    np.testing.assert_allclose(model.body_pos, replay.sim.model.body_pos)  # the kinematics stay ours


def test_auto_draws_the_meshes_and_they_differ_from_the_primitives(replay):
    meshed = render.still(replay, 5, 320, 180)
    plain = render.still(replay, 5, 320, 180, look="primitives")
    assert render.look_used(replay) == "meshes"
    dark = lambda img: int((img.max(axis=2) < 80).sum())  # noqa: E731  (Menagerie's OP3 is near black)
    assert dark(meshed) > 2 * dark(plain) > 0 or dark(meshed) > 200
    assert np.abs(meshed.astype(int) - plain.astype(int)).mean() > 2


def test_validate_render_uses_the_meshes(tmp_path, capsys, replay):
    spec = replay.sim.spec
    traj = save_trajectory(Trajectory(spec.joint_names, replay.commanded, 30.0), tmp_path / "t.npz")
    out = tmp_path / "m.mp4"
    code = main(["validate", str(traj), "--robot", "op3", "--render", str(out), "--size", "320x180"])
    assert code in (0, 1)  # the verdict does not matter here, the picture does
    assert f"video: {out} (robot drawn with its meshes)" in capsys.readouterr().out
