"""scripts/test.sh's two passes: ``--split parallel`` runs everything but the tests marked realtime,
``--split serial`` only those, so that together they run every test exactly once; ``--run-slow`` still
decides about the slow ones in either pass; every test without an ``xdist_group`` gets its file's, so
``--dist loadgroup`` keeps a file on one worker."""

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
