"""Camera maths and Sim(3) fitting: closed forms, round trips, hand-worked cases."""

from __future__ import annotations

import numpy as np
import pytest

from eagle_cli.geometry.camera import (
    camera_to_world,
    closed_form_inverse_se3,
    look_at_c2w,
    project_points,
    project_world_points,
    random_rotation,
    rotation_about_axis,
    rz_90,
    unproject_pixels,
    world_to_camera,
)
from eagle_cli.geometry.sim3 import Sim3, pycolmap_sim3_robust, ransac_sim3, umeyama_sim3

K = np.array([[500.0, 0.0, 320.0], [0.0, 480.0, 240.0], [0.0, 0.0, 1.0]])


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = random_rotation(rng)
    T[:3, 3] = rng.normal(size=3) * 3
    return T


def test_unproject_hand_example() -> None:
    # pixel (col 320, row 240) has centre (320.5, 240.5): 0.5 px right/down of the principal point
    p = unproject_pixels(320.5, 240.5, 2.0, K)
    assert np.allclose(p, [0.5 * 2.0 / 500.0, 0.5 * 2.0 / 480.0, 2.0])
    # principal point itself is on the optical axis; z is z-depth, not ray length
    assert np.allclose(unproject_pixels(320.0, 240.0, 3.0, K), [0, 0, 3.0])
    assert np.allclose(unproject_pixels(820.0, 240.0, 1.0, K), [1.0, 0, 1.0])


def test_lifting_inverts_projection() -> None:
    rng = np.random.default_rng(0)
    c2w = _random_pose(rng)
    pts_cam = np.column_stack([rng.uniform(-2, 2, 200), rng.uniform(-2, 2, 200), rng.uniform(0.3, 9, 200)])
    world = camera_to_world(c2w, pts_cam)
    uv, z = project_world_points(world, c2w, K)
    back = camera_to_world(c2w, unproject_pixels(uv[:, 0], uv[:, 1], z, K))
    assert np.allclose(back, world, atol=1e-9)
    assert np.allclose(world_to_camera(c2w, world), pts_cam, atol=1e-9)
    uv2, _ = project_points(unproject_pixels(uv[:, 0], uv[:, 1], z, K), K)
    assert np.allclose(uv2, uv, atol=1e-9)


def test_project_behind_camera_is_nan() -> None:
    uv, z = project_points(np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]]), K)
    assert np.isnan(uv[0]).all() and np.allclose(uv[1], [320, 240]) and z[0] == -1.0


def test_closed_form_inverse_matches_linalg() -> None:
    rng = np.random.default_rng(1)
    T = np.stack([_random_pose(rng) for _ in range(5)])
    assert np.allclose(closed_form_inverse_se3(T), np.linalg.inv(T), atol=1e-12)


def test_rz90_matches_reference_matrix() -> None:
    ref = np.array([[6.123e-17, 1, 0, 0], [-1, 6.123e-17, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    assert np.allclose(rz_90(), ref, atol=1e-18)
    assert np.allclose(rz_90()[:3, :3], rotation_about_axis([0, 0, 1], -np.pi / 2))


def test_look_at_points_optical_axis_at_target() -> None:
    c2w = look_at_c2w([1.0, 2.0, 1.5], [4.0, -1.0, 0.5])
    uv, z = project_world_points(np.array([[4.0, -1.0, 0.5]]), c2w, K)
    assert np.allclose(uv, [[320, 240]]) and z[0] > 0
    # world up (+z) appears up in the image (smaller v)
    uv_up, _ = project_world_points(np.array([[4.0, -1.0, 1.0]]), c2w, K)
    assert uv_up[0, 1] < 240


def _random_sim3(rng: np.random.Generator) -> Sim3:
    return Sim3(float(rng.uniform(0.2, 5.0)), random_rotation(rng), rng.normal(size=3) * 4)


@pytest.mark.parametrize("seed", range(5))
def test_umeyama_recovers_exact_sim3(seed: int) -> None:
    rng = np.random.default_rng(seed)
    T = _random_sim3(rng)
    src = rng.normal(size=(30, 3))
    fit = umeyama_sim3(src, T.apply(src))
    assert fit.scale == pytest.approx(T.scale, rel=1e-10)
    assert np.allclose(fit.R, T.R, atol=1e-10) and np.allclose(fit.t, T.t, atol=1e-9)
    # minimal case: 3 non-collinear points determine it too
    fit3 = umeyama_sim3(src[:3], T.apply(src[:3]))
    assert np.allclose(fit3.matrix(), T.matrix(), atol=1e-8)


def test_umeyama_never_returns_reflection() -> None:
    rng = np.random.default_rng(3)
    src = rng.normal(size=(20, 3))
    dst = src * np.array([1.0, 1.0, -1.0])  # mirror image: best proper rotation has det +1
    assert np.linalg.det(umeyama_sim3(src, dst).R) == pytest.approx(1.0)


def test_umeyama_rejects_degenerate() -> None:
    with pytest.raises(ValueError):
        umeyama_sim3(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError):
        umeyama_sim3(np.ones((5, 3)), np.zeros((5, 3)))


def _with_outliers(seed: int) -> tuple[Sim3, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    T = _random_sim3(rng)
    src = rng.normal(size=(60, 3)) * 2
    dst = T.apply(src) + rng.normal(size=src.shape) * 1e-3
    out = rng.choice(60, size=18, replace=False)  # 30 %
    dst[out] += rng.normal(size=(18, 3)) * 5 * T.scale + 2 * T.scale
    is_out = np.zeros(60, bool)
    is_out[out] = True
    return T, src, dst, is_out


@pytest.mark.parametrize("seed", range(4))
def test_ransac_robust_to_30_percent_outliers(seed: int) -> None:
    T, src, dst, is_out = _with_outliers(seed)
    plain = umeyama_sim3(src, dst)
    assert abs(plain.scale - T.scale) / T.scale > 1e-3  # the outliers do corrupt least squares
    fit = ransac_sim3(src, dst, threshold=0.02 * T.scale + 0.01, iterations=300, seed=seed)
    assert fit.transform.scale == pytest.approx(T.scale, rel=1e-3)
    assert np.allclose(fit.transform.R, T.R, atol=2e-3)
    assert np.array_equal(fit.inliers, ~is_out)


def test_pycolmap_robust_estimator_agrees() -> None:
    T, src, dst, is_out = _with_outliers(7)
    fit = pycolmap_sim3_robust(src, dst, threshold=0.02 * T.scale + 0.01)
    assert fit.transform.scale == pytest.approx(T.scale, rel=1e-3)
    assert np.allclose(fit.transform.R, T.R, atol=2e-3)
    assert fit.inliers[~is_out].all()


def test_sim3_algebra() -> None:
    rng = np.random.default_rng(11)
    A, B = _random_sim3(rng), _random_sim3(rng)
    x = rng.normal(size=(7, 3))
    assert np.allclose(A.compose(B).apply(x), A.apply(B.apply(x)))
    assert np.allclose(A.inverse().apply(A.apply(x)), x)
    assert np.allclose(Sim3.from_matrix(A.matrix()).matrix(), A.matrix())
    assert np.allclose(Sim3.from_dict(A.to_dict()).matrix(), A.matrix())


def test_sim3_carries_poses_and_depth() -> None:
    # a camera observing a point: after a Sim(3) the aligned camera sees the transformed point at
    # the same pixel with depth scaled by s
    rng = np.random.default_rng(5)
    c2w = look_at_c2w([0.0, 0.0, 0.0], [1.0, 1.0, 0.2])
    X = np.array([2.0, 2.1, 0.5])
    uv, z = project_world_points(X[None], c2w, K)
    T = _random_sim3(rng)
    c2w_b = T.apply_to_c2w(c2w)
    lifted = camera_to_world(c2w_b, unproject_pixels(uv[:, 0], uv[:, 1], z * T.scale, K))
    assert np.allclose(lifted[0], T.apply(X), atol=1e-9)


def test_pose_alignment_fixes_rotation_on_a_straight_path() -> None:
    # camera centres on a line leave the rotation about that line free; whole poses fix it
    from eagle_cli.geometry.sim3 import sim3_from_poses

    rng = np.random.default_rng(2)
    T = _random_sim3(rng)
    src = []
    for k in range(12):
        c2w = look_at_c2w([0.1 * k, 0.0, 1.5], [0.1 * k + rng.normal(), 3.0, 1.0 + rng.normal()])
        src.append(c2w)
    src = np.stack(src)
    dst = T.apply_to_c2w(src)
    dst[3, :3, 3] += 1.0  # one bad pose
    fit = sim3_from_poses(src, dst, threshold=0.05, angle_threshold_deg=2.0, iterations=100)
    assert fit.transform.scale == pytest.approx(T.scale, rel=1e-9)
    assert np.allclose(fit.transform.R, T.R, atol=1e-9)
    assert fit.inliers.sum() == 11 and not fit.inliers[3]


def test_dlt_triangulation_hand_example() -> None:
    from eagle_cli.vq3d.colmap import triangulate_dlt

    X = np.array([0.4, -0.2, 3.0])
    c2ws = [np.eye(4), look_at_c2w([1.0, 0.0, 0.0], X)]
    Ps, xy = [], []
    for c2w in c2ws:
        P = K @ closed_form_inverse_se3(c2w)[:3]
        h = P @ np.append(X, 1)
        Ps.append(P)
        xy.append(h[:2] / h[2])
    assert np.allclose(triangulate_dlt(np.stack(Ps), np.stack(xy)), X, atol=1e-9)
