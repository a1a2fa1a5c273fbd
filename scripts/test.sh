#!/usr/bin/env bash
# Set up (idempotent) and run the whole test suite plus the linter. Extra arguments go to pytest, whose
# two passes (the parallel one and the realtime tests beside it) scripts/pytest-passes.sh runs.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
cd "$root"
.venv/bin/ruff check .
exec "$root/scripts/pytest-passes.sh" "$@"
