"""Shared test fixtures.

Third-party sample files live in ``../shared/data`` beside the checkout (see its SOURCES.md). They are
never copied into the repository; tests that need them use ``shared_file(...)``, which skips cleanly when
the folder is absent (a user's fresh machine).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# pytest-xdist runs one worker per core (scripts/test.sh): in a worker torch (OpenMP) keeps to one thread,
# or two workers' thread pools share two cores and spin-wait for each other (tests/test_evaluate.py's FGD
# training: 23-35 s of CPU with torch's default of a thread per core, 13-15 s with one). Set here, before
# any test file imports torch.
if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ.setdefault("OMP_NUM_THREADS", "1")

pytest_plugins = ["_shared_artifacts"]  # session fixtures: retargeted GENEA clips, one headless Chromium

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("EMBODY_SHARED_DATA", REPO.parent / "shared" / "data"))


def shared_path(*parts: str) -> Path:
    """Path of a third-party sample file; skips the calling test when it is not on this machine."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"third-party sample {path} not present")
    return path


@pytest.fixture
def shared_file():
    return shared_path


# ------------------------------------------------------------------------ the slow and realtime markers
def pytest_addoption(parser):
    parser.addoption("--run-slow", action="store_true", default=False,
                     help="also run the tests marked slow (real-time end-to-end runs); CI passes it")
    parser.addoption("--split", choices=("parallel", "serial"), default=None,
                     help="parallel: leave out the tests marked realtime (scripts/pytest-passes.sh runs the "
                          "rest under pytest-xdist at nice 5); serial: only those, beside it at normal "
                          "priority")


REALTIME_MARK = "pytest.mark.realtime"


def _may_hold_realtime_tests(path: Path) -> bool:
    """Whether a test file names the realtime marker: the serial pass imports only those files, so it
    does not import (and build module fixtures for) the ~80 files that have no realtime test."""
    return REALTIME_MARK in path.read_text(encoding="utf-8")


def pytest_ignore_collect(collection_path, config):
    if (config.getoption("--split") == "serial" and collection_path.suffix == ".py"
            and collection_path.name.startswith("test_") and not _may_hold_realtime_tests(collection_path)):
        return True
    return None


def pytest_collection_modifyitems(config, items):
    if config.getoption("--split") == "parallel":
        # The parallel pass collects every file: it checks that the serial pass's text filter
        # (_may_hold_realtime_tests) can see every realtime test, so none is silently run by neither pass.
        hidden = sorted({str(item.path.name) for item in items if "realtime" in item.keywords
                         and not _may_hold_realtime_tests(item.path)})
        if hidden:
            raise pytest.UsageError(f"error: {', '.join(hidden)}: marks tests realtime without writing "
                                    f"{REALTIME_MARK} (the serial pass would not collect them)")
    for item in items:
        # Under pytest-xdist's --dist loadgroup (scripts/pytest-passes.sh) a test file stays on one worker,
        # so its module fixtures are built once; a group named across files (_shared_artifacts.GENEA_WORKER)
        # keeps those files together instead.
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::", 1)[0]))
    split = config.getoption("--split")
    if split is not None:
        # A test marked realtime measures real time (reply timeouts, deadlines, SCHED_FIFO, a signal
        # mid-stream): a CPU-heavy test on the other core must not be able to make it late.
        keep, drop = [], []
        for item in items:
            (keep if ("realtime" in item.keywords) == (split == "serial") else drop).append(item)
        if drop:
            config.hook.pytest_deselected(items=drop)
        items[:] = keep
    if config.getoption("--run-slow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --run-slow (CI does)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


# ------------------------------------------------------------------------------ shared fixtures
@pytest.fixture(scope="session")
def op3():
    """The OP3 robot description (configs/robots/op3.yaml), loaded once."""
    from embody.robot import load_robot

    return load_robot("op3")


def _free_udp_port() -> int:
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.fixture
def free_udp_port():
    """``free_udp_port()``: a UDP port on 127.0.0.1 that nothing listens on right now (a dead receiver)."""
    return _free_udp_port


@pytest.fixture(scope="session")
def tiny_models(tmp_path_factory):
    """(audio, text): tiny random-weight data2vec models saved in the Hugging Face layout, made once."""
    from _shared_artifacts import tiny_data2vec

    return tiny_data2vec(tmp_path_factory)


class Loopback:
    """The servo emulator in this process behind ``sim.servos.loopback.LoopbackPort``, on a simulated
    clock (``embody.stream.schedule.SimulatedClock``) that the streaming loop shares: ``embody stream
    --port loopback`` (or any ``DynamixelSink`` on port ``loopback``) plays seconds of motion in its
    computing time, every byte through dynamixel-sdk, faults at their times, and no tick is ever late
    however busy the machine. A robot on several adapters gets one emulator per bus
    (``start(robot, bus="legs")``, port ``loopback-legs``, as ``--port legs=loopback-legs``).
    ``commands()``: every write the servos received (as ``--record`` writes)."""

    port = "loopback"

    def __init__(self, monkeypatch) -> None:
        import embody.servo.bus as driver
        from embody.stream import schedule

        self.clock = schedule.SimulatedClock()
        monkeypatch.setattr(schedule, "CLOCK", self.clock)
        real = driver.PolledPortHandler
        self.sims: dict[str, object] = {}  # port name -> SimulatedBus

        def make_port(name, latency_ms):
            if not name.startswith(self.port):
                return real(name, latency_ms)
            from sim.servos.loopback import LoopbackPort

            assert name in self.sims, f"Loopback.start(...) for {name} first"
            return LoopbackPort(self.sims[name].bus, name, latency_ms)

        monkeypatch.setattr(driver, "PolledPortHandler", make_port)

    @property
    def sim(self):
        """The emulator of the robot's one bus (``start(robot)`` without ``bus``)."""
        return self.sims.get(self.port)

    def port_of(self, bus: str | None = None) -> str:
        return self.port if bus is None else f"{self.port}-{bus}"

    def start(self, robot, faults: str | None = None, physics: bool = False,
              registers: dict[str, int] | None = None, bus: str | None = None) -> Loopback:
        from embody.robot import load_robot
        from sim.servos.server import SimulatedBus

        spec = robot if hasattr(robot, "joints") else load_robot(robot)
        part = spec if bus is None else spec.on_bus(bus)
        self.sims[self.port_of(bus)] = SimulatedBus.from_robot(part, faults=faults, physics=physics,
                                                               registers=registers, clock=self.clock.now)
        return self

    def commands(self, bus: str | None = None) -> list[dict]:
        from sim.servos.runner import record_lines

        return record_lines(self.sims[self.port_of(bus)])


@pytest.fixture
def loopback(monkeypatch):
    return Loopback(monkeypatch)
