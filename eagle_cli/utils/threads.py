"""torch's CPU thread count, set once by whoever runs the model (runner, workers, trainer)."""

from __future__ import annotations


def set_torch_threads(n: int) -> None:
    """n > 0: use n torch CPU threads; 0: leave torch's default. The localizers never set it, so a
    run's thread count is `runner.torch_threads` (a runtime option, not in the config hash)."""
    if n > 0:
        import torch

        torch.set_num_threads(int(n))
