"""Session fixtures for artifacts that several test files build identically and that cost seconds of CPU:
the GENEA 2023 samples retargeted (and validated) per robot, the tiny data2vec models, and one headless
Chromium.

Loaded by tests/conftest.py (``pytest_plugins``). Each pytest process builds its own copy on first use
(under pytest-xdist every worker has its own session and its own ``tmp_path_factory`` folder), so nothing
is shared through a fixed path; files made by ``built_once`` (the tiny models and checkpoint) are shared
by scripts/pytest-passes.sh's two passes and all their workers through the fresh folder it names in
``$EMBODY_TEST_ARTIFACTS``. What a fixture hands out is shared by every test that asks for it:
trajectories come back read-only and reports (retargeting and validation) as copies, so a test cannot
change what the next one sees.
"""

from __future__ import annotations

import copy
import fcntl
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

#: Mark for tests that use ``genea_clips``: under ``pytest -n 2 --dist loadgroup`` they all run on one
#: worker, so each clip is retargeted once in the whole run (other --dist modes ignore the mark).
GENEA_WORKER = pytest.mark.xdist_group("genea_clips")


class GeneaClips:
    """The GENEA 2023 sample clips (third-party data, ``shared/data/genea2023``) retargeted to a robot with
    its ``retarget:`` section as written (no profile), and that trajectory validated, each at most once.

    ``retargeted(robot, clip)`` is ``retarget.retarget_motion(read_bvh(clip), load_robot(robot),
    source=clip)``; ``validated(robot, clip)`` is ``sim.validate.validate`` of that trajectory. A clip
    that is not on this machine skips the calling test."""

    def __init__(self) -> None:
        self._robots: dict = {}
        self._motions: dict = {}
        self._retargeted: dict = {}
        self._validated: dict = {}

    def robot(self, name: str):
        from embody.robot import load_robot

        if name not in self._robots:
            self._robots[name] = load_robot(name)
        return self._robots[name]

    def motion(self, clip: str):
        """The clip as read from its BVH (a copy: scipy's rotations refuse read-only arrays)."""
        from conftest import shared_path

        from embody.motion import read_bvh

        if clip not in self._motions:
            self._motions[clip] = read_bvh(shared_path("genea2023", f"{clip}.bvh"))
        return self._motions[clip].copy()

    def retargeted(self, robot: str, clip: str):
        """(trajectory, report) of the clip on the robot; the trajectory's positions are read-only."""
        from retarget import retarget_motion

        key = (robot, clip)
        if key not in self._retargeted:
            traj, report = retarget_motion(self.motion(clip), self.robot(robot), source=clip)
            traj.positions.flags.writeable = False
            self._retargeted[key] = (traj, report)
        traj, report = self._retargeted[key]
        return traj, copy.deepcopy(report)

    def validated(self, robot: str, clip: str):
        """``sim.validate.validate`` of ``retargeted(robot, clip)``'s trajectory (a copy of the report)."""
        from sim.validate import validate

        key = (robot, clip)
        if key not in self._validated:
            traj, _ = self.retargeted(robot, clip)
            self._validated[key] = validate(self.robot(robot), traj, source=clip)
        return copy.deepcopy(self._validated[key])


def tiny_data2vec(tmp_path_factory) -> tuple[Path, Path]:
    """(audio, text): the tiny random-weight data2vec models of ``embody.gesture.toy`` (seeded, so every
    caller would make the same files), made once per session under its base temporary folder."""
    from embody.gesture.toy import make_tiny_data2vec

    root = built_once(tmp_path_factory, "tiny_data2vec", make_tiny_data2vec)
    return root / "audio", root / "text"


ARTIFACTS_ENV = "EMBODY_TEST_ARTIFACTS"


def built_once(tmp_path_factory, name: str, build: Callable[[Path], object]) -> Path:
    """Folder ``name``, filled by ``build(folder)`` once: under ``$EMBODY_TEST_ARTIFACTS`` when set
    (scripts/pytest-passes.sh names a fresh folder, so its serial pass and every xdist worker reuse what the
    first one built; a file lock makes the others wait for it, and a build that failed half-way is redone),
    else under this session's base temporary folder."""
    shared = os.environ.get(ARTIFACTS_ENV)
    base = Path(shared) if shared else tmp_path_factory.getbasetemp()
    base.mkdir(parents=True, exist_ok=True)
    root, done = base / name, base / f"{name}.done"
    with open(base / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            shutil.rmtree(root, ignore_errors=True)
            root.mkdir()
            build(root)
            done.touch()
    return root


@pytest.fixture(scope="session")
def genea_clips() -> GeneaClips:
    return GeneaClips()


@pytest.fixture(scope="session")
def browser():
    """One headless Chromium for the session (tests/browser.py); skips where none is installed."""
    from browser import Browser

    b = Browser()
    yield b
    b.close()
