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
