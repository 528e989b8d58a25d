from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def shared_dir() -> Path:
    env = os.environ.get("EAGLE_SHARED")
    return Path(env) if env else REPO.parent / "shared"


@pytest.fixture(scope="session")
def shared() -> Path:
    p = shared_dir()
    if not (p / "data" / "real").is_dir():
        pytest.fail(f"shared data not found at {p} (set EAGLE_SHARED)")
    return p
