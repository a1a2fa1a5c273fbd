"""Shared test fixtures.

Third-party sample files live in ``../shared/data`` beside the checkout (see its SOURCES.md). They are
never copied into the repository; tests that need them use ``shared_file(...)``, which skips cleanly when
the folder is absent (a user's fresh machine).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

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
