#!/usr/bin/env bash
# One idempotent set-up for a fresh machine: system libraries for offscreen rendering (when root),
# a virtual environment in .venv, torch's CPU wheel first, then embody with its test tools.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

# MuJoCo renders offscreen through EGL (Mesa llvmpipe) or OSMesa, espeak-ng synthesises the
# synthetic corpus's speech, and headless Chromium opens the report pages in the tests; install them
# when missing and we may.
if ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1' || ! ldconfig -p 2>/dev/null | grep -q 'libOSMesa.so' || ! command -v espeak-ng >/dev/null || ! command -v chromium >/dev/null; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        echo "setup: installing Mesa EGL/OSMesa (offscreen rendering), espeak-ng and chromium" >&2
        (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
            libegl1 libgl1-mesa-dri libosmesa6 espeak-ng chromium >/dev/null) || echo "setup: apt-get failed; rendering, speech-synthesis and browser tests will skip" >&2
    else
        echo "setup: no libEGL/libOSMesa and not root; rendering will be unavailable" >&2
    fi
fi

py="${PYTHON:-python3}"
[ -x .venv/bin/python ] || "$py" -m venv .venv
pip=(.venv/bin/python -m pip -q --disable-pip-version-check)

# torch first and pinned: on these machines torch==2.13.0 is a local CPU wheel; a looser request
# would download a multi-GB CUDA build. On other machines use PyTorch's CPU index (see README).
if ! .venv/bin/python -c 'import torch' 2>/dev/null; then
    echo "setup: installing torch==2.13.0 (CPU)" >&2
    "${pip[@]}" install "torch==2.13.0" || "${pip[@]}" install "torch==2.13.0" --index-url https://download.pytorch.org/whl/cpu
fi

# Re-install the project only when its metadata changed (editable install: code changes need nothing).
stamp=".venv/.setup-stamp"
want="$(sha256sum pyproject.toml | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ] || ! .venv/bin/python -c 'import embody' 2>/dev/null; then
    echo "setup: installing embody and its dependencies" >&2
    "${pip[@]}" install -e ".[test]"
    echo "$want" > "$stamp"
fi
