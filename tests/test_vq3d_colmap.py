"""pycolmap SfM on a rendered sequence: camera centres and orientations close to the truth after Sim(3)."""

from __future__ import annotations

import numpy as np
import pytest

from eagle_cli.config import ColmapConfig, VQ3DConfig
from eagle_cli.geometry.camera import camera_center, camera_to_world, unproject_pixels
from eagle_cli.vq3d.colmap import merge_aligned_models, run_sfm, select_sfm_frames
from eagle_cli.vq3d.geometry import align_geometry
from tests.vq3d_scene import CUBE_CENTER, camera_path, cube_box, render

K = np.array([[260.0, 0.0, 160.0], [0.0, 260.0, 120.0], [0.0, 0.0, 1.0]])
N = 18


@pytest.fixture(scope="module")
def sequence() -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    poses = camera_path(N, seed=0)
    return poses, [render(p, K, 320, 240) for p in poses]


@pytest.fixture(scope="module")
def models(sequence):
    poses, frames = sequence
    cfg = VQ3DConfig(colmap={'max_features': 2048})
    return run_sfm([f[0] for f in frames], list(range(N)), (320, 240), K, cfg, clip_uid="render")


def _rot_err_deg(A: np.ndarray, B: np.ndarray) -> float:
    c = (np.trace(A.T @ B) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))


def test_sfm_registers_and_matches_truth_after_sim3(sequence, models) -> None:
    poses, _ = sequence
    g = models[0]
    assert g.valid.sum() >= N - 2, g.info
    for method in ("umeyama", "poses"):
        aligned, rep = align_geometry(g, poses, np.ones(N, bool), method, threshold=0.1, iterations=200)
        idx = np.flatnonzero(aligned.valid)
        err = np.linalg.norm(camera_center(aligned.c2w[idx]) - camera_center(poses[idx]), axis=1)
        # the camera walks about 1 m through a 6 m room: centres within 10 cm, rotations within 2 degrees
        assert np.median(err) < 0.05 and err.max() < 0.1, (method, err)
        rot = [_rot_err_deg(aligned.c2w[i][:3, :3], poses[i][:3, :3]) for i in idx]
        assert max(rot) < 2.0, (method, rot)
        assert 0.0 < rep.rmse < 0.1


def test_sparse_depth_lifts_the_cube(sequence, models) -> None:
    poses, frames = sequence
    cfg = VQ3DConfig(colmap={'max_features': 2048}, align_min_pairs=5)
    merged = merge_aligned_models(models, poses, np.ones(N, bool), "poses", cfg)
    assert merged.info["aligned"] and merged.valid.sum() >= N - 2
    rel = []
    for f in np.flatnonzero(merged.valid):
        # every sparse depth (benchmark units after alignment) agrees with the renderer's depth map there
        xy, z, _ = merged.depth.obs[int(f)]
        z_true = frames[f][1][xy[:, 1].astype(int), xy[:, 0].astype(int)]
        rel.append(np.median(np.abs(z - z_true) / z_true))
        box = cube_box(frames[f][2])
        uv = 0.5 * (box[:2] + box[2:])
        ds = merged.depth.sample(int(f), uv, box, "box", 0.3)
        assert np.isfinite(ds.depth) and ds.support >= 3 and ds.tau > 0
        p = camera_to_world(merged.c2w[f], unproject_pixels(uv[0], uv[1], ds.depth, K))
        assert np.linalg.norm(p - CUBE_CENTER) < 0.5  # the cube is 0.4 m wide, 2-3 m away
    assert np.median(rel) < 0.02, rel


def test_frame_selection_covers_tracks_and_query_frames() -> None:
    cfg = ColmapConfig(max_frames=20, track_frames=5, context_frames=2)
    sel = select_sfm_frames(300, [(list(range(100, 140)), 180), (list(range(10, 13)), 60)], cfg)
    assert len(sel) == 20 and sel == sorted(set(sel))
    assert {180, 60, 100, 139, 10, 11, 12, 8, 9, 98, 99} <= set(sel)
    assert min(sel) == 8 and max(sel) == 180
    # over budget: query frames are always kept
    tight = ColmapConfig(max_frames=4, track_frames=5, context_frames=0)
    sel2 = select_sfm_frames(300, [(list(range(100, 140)), 180), (list(range(10, 13)), 60)], tight)
    assert {60, 180} <= set(sel2) and len(sel2) == 4
