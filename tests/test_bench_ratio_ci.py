"""The bootstrap interval that bench/bench_preprocess.py reports for its preprocess / floor ratios."""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from bench_preprocess import ratio_of_sums_ci  # noqa: E402


def test_a_constant_ratio_has_a_zero_width_interval():
    den = [5.1, 6.3, 4.8, 5.9]
    lo, hi = ratio_of_sums_ci([0.9 * d for d in den], den)
    assert lo == pytest.approx(0.9) and hi == pytest.approx(0.9)


def test_the_interval_lies_within_the_resampled_extremes_and_holds_the_estimate():
    """Brute force for 3 pairs: every resample is one of the 27 index triples, so the interval must lie
    inside their smallest and largest ratio of sums, and contain the full sample's ratio."""
    num, den = [4.0, 5.0, 4.5], [5.0, 5.2, 5.6]
    ratios = [sum(num[i] for i in t) / sum(den[i] for i in t) for t in itertools.product(range(3), repeat=3)]
    lo, hi = ratio_of_sums_ci(num, den)
    assert min(ratios) <= lo < sum(num) / sum(den) < hi <= max(ratios)


def test_pairs_are_resampled_together():
    """A machine that speeds up and slows down moves both runs of a pair: resampled as pairs the ratio
    is exact, resampled separately it would spread."""
    den = [3.0, 9.0, 4.0, 8.0, 5.0]
    lo, hi = ratio_of_sums_ci([d * 0.8 for d in den], den)
    assert hi - lo < 1e-12


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="paired runs"):
        ratio_of_sums_ci([1.0], [1.0])
    with pytest.raises(ValueError, match="paired runs"):
        ratio_of_sums_ci([1.0, 2.0], [1.0])
