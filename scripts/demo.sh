#!/usr/bin/env bash
# Set up (idempotent) and run the embedded default: no hardware, no GPU, no network. Arguments go to `embody demo`.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
cd "$root"
exec .venv/bin/embody demo "$@"
