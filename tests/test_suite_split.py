"""scripts/test.sh's two passes: ``--split parallel`` runs everything but the tests marked realtime,
``--split serial`` only those, so that together they run every test exactly once; ``--run-slow`` still
decides about the slow ones in either pass; every test without an ``xdist_group`` gets its file's, so
``--dist loadgroup`` keeps a file on one worker; scripts/pytest-passes.sh runs the two at the same time
(the parallel one at nice 5), prints the serial one's output last and combines their exit codes."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest_plugins = ["pytester"]


@pytest.fixture(autouse=True)
def _no_plugins_inside(monkeypatch):
    monkeypatch.setenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", "1")  # the inner runs load no xdist, hypothesis...

CONFTEST = Path(__file__).with_name("conftest.py").read_text()
TESTS = """
import pytest

def test_plain():
    pass

@pytest.mark.realtime
def test_timed():
    pass

@pytest.mark.realtime
@pytest.mark.slow
def test_timed_and_slow():
    pass

@pytest.mark.slow
def test_slow():
    pass

def test_grouped_by_its_file(request):
    assert request.node.get_closest_marker("xdist_group").args == ("test_split.py",)

@pytest.mark.xdist_group("shared")
def test_a_named_group_is_kept(request):
    assert [m.args for m in request.node.iter_markers("xdist_group")] == [("shared",)]
"""


def _run(pytester, *args):
    pytester.makeconftest(CONFTEST)
    pytester.makeini("[pytest]\nmarkers =\n    slow: x\n    realtime: x\n")
    pytester.makepyfile(test_split=TESTS)
    result = pytester.runpytest("-p", "no:cacheprovider", "-rA", *args)
    ran = {line.split("::")[1] for line in result.outlines if line.startswith(("PASSED", "SKIPPED"))
           and "::" in line}
    return result, ran


def test_the_two_passes_run_every_test_once(pytester):
    parallel, ran_parallel = _run(pytester, "--split", "parallel", "--run-slow")
    parallel.assert_outcomes(passed=4, deselected=2)
    serial, ran_serial = _run(pytester, "--split", "serial", "--run-slow")
    serial.assert_outcomes(passed=2, deselected=4)
    assert ran_parallel == {"test_plain", "test_slow", "test_grouped_by_its_file",
                            "test_a_named_group_is_kept"}
    assert ran_serial == {"test_timed", "test_timed_and_slow"}


def test_without_run_slow_the_slow_ones_skip_in_both_passes(pytester):
    _run(pytester, "--split", "parallel")[0].assert_outcomes(passed=3, skipped=1, deselected=2)
    _run(pytester, "--split", "serial")[0].assert_outcomes(passed=1, skipped=1, deselected=4)


def test_without_split_every_test_runs(pytester):
    _run(pytester, "--run-slow")[0].assert_outcomes(passed=6)


def test_the_serial_pass_does_not_import_files_without_realtime_tests(pytester):
    """A file that never names the realtime marker is not even imported by the serial pass (its imports
    and module fixtures cost the serial pass nothing); the parallel pass runs it."""
    pytester.makepyfile(test_plain_only="raise RuntimeError('imported')\n")
    _run(pytester, "--split", "serial", "--run-slow")[0].assert_outcomes(passed=2, deselected=4)
    parallel = _run(pytester, "--split", "parallel", "--run-slow")[0]
    parallel.stdout.fnmatch_lines(["*RuntimeError: imported*"])


def test_a_realtime_mark_the_serial_pass_cannot_see_fails_the_parallel_pass(pytester):
    pytester.makepyfile(test_hidden="import pytest\nmark = pytest.mark\n\n"
                                    "@mark.realtime\ndef test_timed():\n    pass\n")
    result = _run(pytester, "--split", "parallel")[0]
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines(["*error: test_hidden.py: marks tests realtime without writing "
                                 "pytest.mark.realtime*"])


# ------------------------------------------------------------- scripts/pytest-passes.sh runs them at once
PASSES = Path(__file__).resolve().parents[1] / "scripts" / "pytest-passes.sh"
RENDEZVOUS = """
import os
import signal
import time
from pathlib import Path

import pytest

def _meet(mine, theirs):
    Path(mine).touch()  # each pass waits for the other: they only meet if they run at the same time
    deadline = time.monotonic() + 60
    while not Path(theirs).exists():
        assert time.monotonic() < deadline, "the other pass never ran beside this one"
        time.sleep(0.05)

def test_parallel_pass_runs_at_a_lower_priority():
    assert os.getpriority(os.PRIO_PROCESS, 0) == min(int(os.environ["BASE_NICE"]) + 5, 19)
    Path("parallel.artifacts").write_text(os.environ["EMBODY_TEST_ARTIFACTS"])
    _meet("parallel.here", "serial.here")

@pytest.mark.realtime
def test_serial_pass_runs_beside_it_at_normal_priority_with_sigint_default():
    assert os.getpriority(os.PRIO_PROCESS, 0) == int(os.environ["BASE_NICE"])
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    _meet("serial.here", "parallel.here")
    assert os.environ["EMBODY_TEST_ARTIFACTS"] == Path("parallel.artifacts").read_text()  # one folder
"""


def _passes(pytester, tests: str, *args: str):
    """scripts/pytest-passes.sh in a project of its own, with this interpreter as its .venv/bin/python."""
    import os
    import subprocess
    import sys

    pytester.makeconftest(CONFTEST)
    pytester.makeini("[pytest]\nmarkers =\n    slow: x\n    realtime: x\n")
    pytester.makepyfile(test_passes=tests)
    venv = pytester.path / ".venv" / "bin"
    venv.mkdir(parents=True, exist_ok=True)
    (venv / "python").write_text(f'#!/bin/sh\nexec "{sys.executable}" "$@"\n')
    (venv / "python").chmod(0o755)
    path = os.pathsep.join(filter(None, [str(Path(__file__).parent), os.environ.get("PYTHONPATH")]))
    env = {**os.environ, "BASE_NICE": str(os.getpriority(os.PRIO_PROCESS, 0)), "PYTHONPATH": path}
    env.pop("EMBODY_TEST_ARTIFACTS", None)
    env.pop("PYTEST_XDIST_WORKER", None)
    proc = subprocess.run(["bash", str(PASSES), "-p", "xdist", "-p", "no:cacheprovider", "-n", "0", *args],
                          cwd=pytester.path, env=env, capture_output=True, text=True, timeout=300)
    return proc


def test_the_passes_run_at_the_same_time_and_the_realtime_one_first_in_line(pytester):
    proc = _passes(pytester, RENDEZVOUS)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    parallel, serial = proc.stdout.split("the realtime tests (--split serial)")
    assert "1 passed" in parallel and "1 passed" in serial  # the serial pass's output comes after
    assert not Path((pytester.path / "parallel.artifacts").read_text()).exists()  # removed at the end


def test_a_failing_realtime_test_fails_the_run_and_is_shown_last(pytester):
    proc = _passes(pytester, "import pytest\n\ndef test_fine():\n    pass\n\n@pytest.mark.realtime\n"
                             "def test_late():\n    assert False, 'a reply came late'\n")
    assert proc.returncode == 1
    assert "a reply came late" in proc.stdout.split("the realtime tests (--split serial)")[1]


def test_a_run_that_selects_no_test_in_either_pass_is_exit_5(pytester):
    assert _passes(pytester, "def helper():\n    pass\n").returncode == 5
    proc = _passes(pytester, "def test_fine():\n    pass\n")  # the serial pass alone selects none
    assert proc.returncode == 0, proc.stdout + proc.stderr
