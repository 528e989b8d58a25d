from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch
from hypothesis import settings

from tests.shared_data import missing_message, shared_dir

# CI runs the property tests with a fixed example sequence, so a red run is reproducible;
# locally hypothesis explores new examples each run.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

REPO = Path(__file__).resolve().parents[1]

# one torch thread per test process, as `eagle predict` runs (runner.torch_threads): the tests that
# build a localizer directly then see the same numbers as the CLI
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def shared() -> Path:
    """The shared data folder with data/real (tests/shared_data.py); a test that needs it fails, never
    skips, without it, saying what is missing and where it goes."""
    msg = missing_message()
    if msg is not None:
        pytest.fail(msg, pytrace=False)
    return shared_dir()
