"""``_shared_artifacts.built_once``: the folder scripts/test.sh's passes and xdist workers share
(``$EMBODY_TEST_ARTIFACTS``) is built by exactly one of them, the others wait for it and reuse it, and a
build that failed half-way is redone rather than handed out."""

from __future__ import annotations

import threading
import time

import pytest
from _shared_artifacts import ARTIFACTS_ENV, built_once


def test_concurrent_callers_build_once_and_all_see_the_whole_build(tmp_path, monkeypatch, tmp_path_factory):
    monkeypatch.setenv(ARTIFACTS_ENV, str(tmp_path / "shared"))
    calls, seen = [], []

    def build(root):
        calls.append(root)
        time.sleep(0.2)  # a second caller arrives while the first is still writing
        (root / "model").write_text("done")

    def call():
        seen.append((built_once(tmp_path_factory, "m", build) / "model").read_text())

    threads = [threading.Thread(target=call) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(calls) == 1 and seen == ["done"] * 3
    assert calls[0] == tmp_path / "shared" / "m"


def test_a_failed_build_is_redone_from_an_empty_folder(tmp_path, monkeypatch, tmp_path_factory):
    monkeypatch.setenv(ARTIFACTS_ENV, str(tmp_path))

    def broken(root):
        (root / "half").write_text("x")
        raise RuntimeError("killed mid-build")

    with pytest.raises(RuntimeError):
        built_once(tmp_path_factory, "m", broken)
    root = built_once(tmp_path_factory, "m", lambda root: (root / "whole").write_text("y"))
    assert sorted(p.name for p in root.iterdir()) == ["whole"]


def test_without_the_variable_each_session_builds_under_its_own_temporary_folder(monkeypatch,
                                                                                tmp_path_factory):
    monkeypatch.delenv(ARTIFACTS_ENV, raising=False)
    root = built_once(tmp_path_factory, "own", lambda root: None)
    assert root == tmp_path_factory.getbasetemp() / "own"


def _tiny_data2vec_in_a_process(tmp_path_factory, out) -> None:
    from _shared_artifacts import tiny_data2vec

    out.put([str(p) for p in tiny_data2vec(tmp_path_factory)])


def test_the_tiny_data2vec_models_are_built_once_for_every_process_that_shares_the_folder(
    tmp_path, monkeypatch, tmp_path_factory
):
    """What the xdist workers and the realtime pass do: separate processes (forked here) asking for the
    tiny data2vec models at the same time get one folder, made by one ``make_tiny_data2vec`` call."""
    import multiprocessing

    import embody.gesture.toy as toy

    monkeypatch.setenv(ARTIFACTS_ENV, str(tmp_path / "shared"))
    log = tmp_path / "builds.log"

    def make(root):  # stands in for the real build (seconds of transformers imports), slow enough to race
        with open(log, "a") as f:
            f.write(f"{root}\n")
        time.sleep(0.3)
        for name in ("audio", "text"):
            (root / name).mkdir(exist_ok=True)
        return root / "audio", root / "text"

    monkeypatch.setattr(toy, "make_tiny_data2vec", make)
    fork = multiprocessing.get_context("fork")
    out = fork.Queue()
    procs = [fork.Process(target=_tiny_data2vec_in_a_process, args=(tmp_path_factory, out)) for _ in range(3)]
    for p in procs:
        p.start()
    seen = [out.get(timeout=30) for _ in procs]
    for p in procs:
        p.join(timeout=30)
    assert [p.exitcode for p in procs] == [0, 0, 0]
    root = tmp_path / "shared" / "tiny_data2vec"
    assert log.read_text().splitlines() == [str(root)]
    assert seen == [[str(root / "audio"), str(root / "text")]] * 3
