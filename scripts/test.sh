#!/usr/bin/env bash
# Set up (idempotent) and run the whole test suite plus the linter. Extra arguments go to pytest.
#
# Two pytest passes: every test not marked `realtime` on all cores (pytest-xdist, one worker per core;
# --dist loadgroup with tests/conftest.py grouping each file, so module fixtures are built once, and the
# files that share a session artifact by their xdist_group), then the `realtime` tests (reply timeouts,
# deadlines, SCHED_FIFO, a signal mid-stream) alone, so no CPU-heavy test on the other core can make
# them late. The exit code is the first failing pass's; a pass that selects no test (exit 5) is not a
# failure unless both select none. Both passes and all workers share one fresh folder for the tiny models
# and checkpoint that several files train (tests/_shared_artifacts.py's built_once), removed at the end.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
cd "$root"
.venv/bin/ruff check .
EMBODY_TEST_ARTIFACTS="$(mktemp -d -t embody-tests.XXXXXX)"
export EMBODY_TEST_ARTIFACTS
trap 'rm -rf "$EMBODY_TEST_ARTIFACTS"' EXIT
set +e
.venv/bin/python -m pytest -n auto --dist loadgroup --split parallel "$@"
parallel=$?
.venv/bin/python -m pytest --split serial "$@"
serial=$?
set -e
if [ "$parallel" = 5 ] && [ "$serial" = 5 ]; then exit 5; fi
for rc in "$parallel" "$serial"; do
    if [ "$rc" != 0 ] && [ "$rc" != 5 ]; then exit "$rc"; fi
done
exit 0
