#!/usr/bin/env bash
# Rebuild the bundled demo checkpoint (embody/assets/demo_model/) from nothing but this repository:
# seeded random speech encoders -> synthetic co-speech corpus (espeak-ng) -> embody prepare genea2023
# -> embody train csmp / gesture --config configs/model/demo.yaml. About 30 minutes on a 2-core CPU
# (gesture training, 4000 steps at 0.3-0.6 s/step single-threaded, is most of it).
# Work files (corpus, cache, runs) go to build/demo_model/ (or --work DIR); --fresh starts over.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
command -v espeak-ng >/dev/null || { echo "error: espeak-ng is needed to synthesise the corpus (scripts/setup.sh installs it)" >&2; exit 2; }
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
exec .venv/bin/python -m embody.demo.training "$@"
