"""The video's visual-mesh cache ($XDG_CACHE_HOME/embody/visual) under parallel writers: each writer fills a
temporary file of its own and renames it into place, and an unreadable cache file (half-written by a
process that died) is rebuilt, never a crash."""

from __future__ import annotations

import numpy as np

from sim import render

MJCF = """<mujoco>
  <asset><mesh name="tet" vertex="0 0 0  0.1 0 0  0 0.1 0  0 0 0.1"/></asset>
  <worldbody>
    <body name="box"><geom type="box" size="0.05 0.05 0.05"/></body>
    <body name="shell" pos="0 0 0.2"><geom type="mesh" mesh="tet" contype="0" conaffinity="0"/></body>
  </worldbody>
</mujoco>
"""


def _model(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    source = tmp_path / "robot" / "model.xml"
    source.parent.mkdir()
    source.write_text(MJCF)
    return source, tmp_path / "cache" / "embody" / "visual"


def test_each_writer_has_its_own_temporary_file_and_leaves_none_behind(tmp_path, monkeypatch):
    source, cache = _model(tmp_path, monkeypatch)
    written, real = [], np.savez_compressed

    def spy(file, **arrays):
        written.append(getattr(file, "name", file))
        return real(file, **arrays)

    monkeypatch.setattr(np, "savez_compressed", spy)
    first = render.visual_meshes(source)
    (cached,) = cache.iterdir()  # the one cache file, no temporary left
    cached.unlink()
    render.visual_meshes(source)  # a second writer of the same entry
    assert len(written) == 2 and len(set(map(str, written))) == 2  # never one file for two writers
    assert all(str(w) != str(cached) for w in written)  # the final name appears only by the rename
    assert [m.body for m in first] == ["shell"] and len(first[0].face) == 4


def test_a_half_written_cache_file_is_rebuilt(tmp_path, monkeypatch):
    source, cache = _model(tmp_path, monkeypatch)
    first = render.visual_meshes(source)
    (cached,) = cache.iterdir()
    whole = cached.read_bytes()
    cached.write_bytes(whole[: len(whole) // 2])
    again = render.visual_meshes(source)
    assert np.array_equal(again[0].vert, first[0].vert) and np.array_equal(again[0].face, first[0].face)
    assert cached.read_bytes() == whole  # and the cache holds the whole file again


def _op3_replay():
    from embody.robot import load_robot
    from embody.trajectory import Trajectory
    from sim.validate import validate

    spec = load_robot("op3")
    q = np.tile(np.array([spec.pose()[n] for n in spec.joint_names]), (2, 1))
    return validate(spec, Trajectory(spec.joint_names, q, 30.0)).replay


def test_the_visual_model_is_compiled_once_per_replay_look_and_mesh_file(tmp_path, monkeypatch):
    import gc

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    replay = _op3_replay()
    body = replay.sim.model.body(1).name
    source = tmp_path / "robot" / "model.xml"
    source.parent.mkdir()
    source.write_text(MJCF.replace('name="shell"', f'name="{body}"'))
    monkeypatch.setattr(render, "visual_source", lambda rep: source)  # this replay's meshes: the tetrahedron
    compiled, real = [], render._compile_visual_model
    monkeypatch.setattr(render, "_compile_visual_model",
                        lambda rep, src: compiled.append(src) or real(rep, src))

    plain, meshes = render._visual_model(replay, "primitives")
    again, _ = render._visual_model(replay, "primitives")
    assert compiled == [None] and not meshes  # the second call reuses the first's model
    assert again is not plain and again.ngeom == plain.ngeom  # ... as a copy of its own:
    plain.vis.global_.offwidth = 4321  # what one caller sets never reaches the next
    assert render._visual_model(replay, "primitives")[0].vis.global_.offwidth != 4321

    meshed, meshes = render._visual_model(replay, "auto")  # another look: another model
    assert meshes and meshed.ngeom == plain.ngeom + 1 and compiled == [None, source]
    assert render._visual_model(replay, "meshes")[0].ngeom == meshed.ngeom and len(compiled) == 2

    source.write_text(MJCF.replace('name="shell"', f'name="{body}"').replace("0 0 0.1", "0 0 0.3 "))
    assert render._visual_model(replay, "auto")[1] and len(compiled) == 3  # the mesh file changed

    other = _op3_replay()  # another replay (its own compiled model): never another's visual model
    render._visual_model(other, "primitives")
    assert len(compiled) == 4
    held = len(render._VISUAL_MODELS)
    del other
    gc.collect()
    assert len(render._VISUAL_MODELS) == held - 1  # an entry goes with its replay's model
