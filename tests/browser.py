"""Open a page in headless Chromium (Debian's ``chromium``): DOM after load, console messages, screenshot.

Tests that use it skip cleanly where no Chromium is installed. Started as root with no sandbox, no GPU
and every background network feature off, in a fresh profile: the page itself must need nothing else.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars"]
CONSOLE = re.compile(r":CONSOLE[:(]")


def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    pytest.skip("no headless Chromium (apt-get install chromium)")


@dataclass
class Opened:
    dom: str
    console: list[str]  # every console line (log, warning, error, uncaught exception)
    screenshot: np.ndarray  # (H, W, 3) uint8


def _run(page: Path, extra: list[str]) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory() as profile:
        cmd = [chromium(), *FLAGS, f"--user-data-dir={profile}", *extra, page.resolve().as_uri()]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=profile)


def open_page(page: Path, width: int = 1200, height: int = 2400) -> Opened:
    from PIL import Image

    dumped = _run(page, ["--enable-logging=stderr", "--v=0", "--dump-dom"])
    console = [ln for ln in dumped.stderr.splitlines() if CONSOLE.search(ln)]
    with tempfile.TemporaryDirectory() as out:
        shot = Path(out) / "shot.png"
        _run(page, [f"--window-size={width},{height}", f"--screenshot={shot}"])
        assert shot.is_file(), "chromium wrote no screenshot"
        rgb = np.asarray(Image.open(shot).convert("RGB"))
    return Opened(dumped.stdout, console, rgb)
