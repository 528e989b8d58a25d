"""Blur score against hand-computed Laplacian variances, and the rolling-window rule."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from eagle_cli.preprocess.blur import blur_flags, laplacian_variance, rolling_median_centred


def test_single_pixel_impulse() -> None:
    # one pixel of value a in an N x N zero image, away from the border: the 4-neighbour Laplacian
    # is -4a at the pixel and +a at its 4 neighbours, 0 elsewhere; mean 0, so var = (16 + 4) a^2 / N^2
    n, a = 32, 200
    img = np.zeros((n, n), np.uint8)
    img[10, 17] = a
    assert laplacian_variance(img) == 20 * a**2 / n**2  # 781.25, exact in binary


def test_one_pixel_checkerboard() -> None:
    # 0/255 checkerboard: every pixel's 4 neighbours have the other value (also at the border under
    # reflect-101), so the Laplacian is +-4*255 = +-1020 with equal counts: var = 1020^2
    img = ((np.indices((24, 40)).sum(0) % 2) * 255).astype(np.uint8)
    assert laplacian_variance(img) == 1020.0**2


def test_random_image_is_the_exact_variance_correctly_rounded() -> None:
    # brute force in exact arithmetic: the Laplacian from a reflect-101 padded int64 copy, its
    # population variance as a Fraction, rounded once to float
    from fractions import Fraction

    img = np.random.default_rng(5).integers(0, 256, (37, 53), dtype=np.uint8)
    p = np.pad(img.astype(np.int64), 1, mode="reflect")  # numpy's "reflect" is OpenCV's reflect-101
    lap = p[:-2, 1:-1] + p[2:, 1:-1] + p[1:-1, :-2] + p[1:-1, 2:] - 4 * p[1:-1, 1:-1]
    n = lap.size
    mean = Fraction(int(lap.sum()), n)
    var = sum((Fraction(int(v)) - mean) ** 2 for v in lap.ravel()) / n
    assert laplacian_variance(img) == float(var)


def test_constant_image_scores_zero() -> None:
    assert laplacian_variance(np.full((20, 30), 77, np.uint8)) == 0.0


def test_rolling_median_hand_worked() -> None:
    s = np.array([5.0, 1.0, 9.0, 3.0, 7.0])
    # window 3 centred: [0,2) [0,3) [1,4) [2,5) [3,5)
    np.testing.assert_allclose(rolling_median_centred(s, 3), [3.0, 5.0, 3.0, 7.0, 5.0])
    # window 4: half = 2, frames [i-2, i+2): {5,1} {5,1,9} {5,1,9,3} {1,9,3,7} {9,3,7}
    np.testing.assert_allclose(rolling_median_centred(s, 4), [3.0, 5.0, 4.0, 5.0, 7.0])
    np.testing.assert_allclose(rolling_median_centred(s, 1), s)


def test_rule_hand_worked() -> None:
    s = np.array([100.0, 100, 20, 100, 100, 34, 36, 100])
    # window 5, ratio 0.35: medians are 100 around both dips -> threshold 35
    np.testing.assert_array_equal(blur_flags(s, 5, 0.35), [0, 0, 1, 0, 0, 1, 0, 0])
    np.testing.assert_array_equal(blur_flags(s, 5, 0.35, abs_threshold=50), [0, 0, 1, 0, 0, 1, 1, 0])


def real_frames(shared: Path, n: int) -> list[np.ndarray]:
    d = shared / "data" / "real" / "davis2016" / "blackswan" / "frames"
    frames = [cv2.imread(str(d / f"{i:05d}.jpg"), cv2.IMREAD_GRAYSCALE) for i in range(n)]
    assert all(f is not None for f in frames)
    return frames


def test_blurred_copy_is_flagged_on_real_frames(shared: Path) -> None:
    frames = real_frames(shared, 30)
    frames[12] = cv2.GaussianBlur(frames[12], (0, 0), 3.0)
    scores = np.array([laplacian_variance(f) for f in frames])
    flags = blur_flags(scores, window=100, ratio=0.35)
    assert np.flatnonzero(flags).tolist() == [12]
    assert not flags[11] and not flags[13]


def test_rolling_median_equals_the_definition_frame_by_frame() -> None:
    """The vectorised median against the docstring's definition, one window at a time (statistics.median
    on the clipped window), for clips shorter than, as long as, and longer than the window; with ties."""
    import statistics

    rng = np.random.default_rng(7)
    for n in (0, 1, 2, 5, 39, 40, 100, 101, 257):
        s = rng.uniform(0.0, 500.0, n)
        if n:
            s[::4] = s[0]  # ties
        for window in (1, 2, 3, 4, 50, 100, 101, 300):
            half = window // 2
            want = [statistics.median(s[max(0, i - half) : min(n, i - half + window)].tolist())
                    for i in range(n)]
            assert rolling_median_centred(s, window).tolist() == want, (n, window)
