from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch
from hypothesis import settings

# CI runs the property tests with a fixed example sequence, so a red run is reproducible;
# locally hypothesis explores new examples each run.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

REPO = Path(__file__).resolve().parents[1]

# one torch thread per test process, as `eagle predict` runs (runner.torch_threads): the tests that
# build a localizer directly then see the same numbers as the CLI
torch.set_num_threads(1)


def shared_dir() -> Path:
    env = os.environ.get("EAGLE_SHARED")
    return Path(env) if env else REPO.parent / "shared"


@pytest.fixture(scope="session")
def shared() -> Path:
    p = shared_dir()
    if not (p / "data" / "real").is_dir():
        pytest.fail(f"shared data not found at {p} (set EAGLE_SHARED)")
    return p
