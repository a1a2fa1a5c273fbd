#!/usr/bin/env bash
# The test suite's two pytest passes, at the same time, with .venv/bin/python in the current folder (the
# repository root; scripts/test.sh sets up and lints first). Extra arguments go to both passes.
#
# - parallel: every test not marked `realtime` on all cores (pytest-xdist, one worker per core and one
#   more, for the time tests spend waiting on SDK timeouts and subprocesses: 185-199 s against 222-282 s
#   with one per core; the two stream tests that timed out once in this pass are now realtime; --dist loadgroup
#   with tests/conftest.py grouping each file, so module fixtures are built once, and the files that
#   share a session artifact by their xdist_group), at a lower CPU priority (nice 5);
# - serial: the `realtime` tests (reply timeouts, deadlines, SCHED_FIFO, a signal mid-stream) in one
#   process beside it at normal priority: the kernel prefers them about 3:1 when they wake, and the CPU
#   they leave idle while they wait goes to the parallel pass instead of being wasted. Not nice 19: the
#   parallel pass's own emulator tests then starved for over 0.4 s while the realtime pass computed and
#   missed the SDK's reply timeout (a catalogue ping test, once in a quiet fresh-clone run); at nice 5
#   the same run passed. Its output is kept and printed after the parallel pass's.
#
# The exit code is the first failing pass's (parallel first); a pass that selects no test (exit 5) is not
# a failure unless both select none. Both passes and all workers share one fresh folder for the tiny
# models and checkpoint that several files train (tests/_shared_artifacts.py's built_once), removed at
# the end.
set -euo pipefail
# Bytecode caches on, whatever the environment says: with PYTHONDONTWRITEBYTECODE set (some sandboxes and
# containers set it), every xdist worker and every `python -m embody` a test starts compiles the project
# again from source and pytest rewrites the asserts of every test file again (~5 s of CPU per pytest
# process, ~0.3 s per subprocess). The caches land in the checkout's git-ignored __pycache__ folders.
unset PYTHONDONTWRITEBYTECODE
# One OpenMP thread per process unless asked otherwise: the cores are shared by the xdist workers and the
# realtime pass, and torch's idle OpenMP threads spin-wait for a while after each parallel region (the
# realtime pass: 49 s of CPU instead of 54; the parallel workers set it in tests/conftest.py too, for a
# plain `pytest -n auto`).
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
PARALLEL_NICE=5
workers=$(( $(nproc) + 1 ))
EMBODY_TEST_ARTIFACTS="$(mktemp -d -t embody-tests.XXXXXX)"
export EMBODY_TEST_ARTIFACTS
serial_log="$(mktemp -t embody-serial-pass.XXXXXX)"
serial_pid=
finish() {
    if [ -n "$serial_pid" ]; then kill "$serial_pid" 2>/dev/null; wait "$serial_pid" 2>/dev/null; fi
    rm -rf "$EMBODY_TEST_ARTIFACTS" "$serial_log"
}
trap finish EXIT
set +e
# A command started with & in a script ignores SIGINT; env gives the serial pass (and the processes its
# tests signal) the default handling back, so Ctrl-C and the SIGINT tests behave as in a shell.
env --default-signal=INT .venv/bin/python -m pytest --split serial "$@" >"$serial_log" 2>&1 &
serial_pid=$!
nice -n "$PARALLEL_NICE" .venv/bin/python -m pytest -n "$workers" --dist loadgroup --split parallel "$@"
parallel=$?
wait "$serial_pid"
serial=$?
serial_pid=
echo "------------------------------------- the realtime tests (--split serial), run beside the parallel pass"
cat "$serial_log"
set -e
if [ "$parallel" = 5 ] && [ "$serial" = 5 ]; then exit 5; fi
for rc in "$parallel" "$serial"; do
    if [ "$rc" != 0 ] && [ "$rc" != 5 ]; then exit "$rc"; fi
done
exit 0
