"""The z-buffer renderer against a brute-force per-pixel ray caster, plus annotation helpers."""

from __future__ import annotations

import numpy as np

from eagle_cli.synth.annotate import QueryParams, Visibility, runs_of, rz_90, select_query, world_to_scan
from eagle_cli.synth.camera_path import intrinsics_from_hfov, look_rotation
from eagle_cli.synth.effects import image_motion
from eagle_cli.synth.render import Renderer
from eagle_cli.synth.scene import Face, Scene, SceneObject, box_faces
from tests.synth_fixtures import ray_box_depth


def _flat(h: int, w: int, value: int) -> np.ndarray:
    return np.full((h, w, 3), value, np.uint8)


def _scene() -> Scene:
    """A 4 x 3 x 2.5 m room with two boxes, one partly hiding the other from the camera below."""
    faces = [
        Face(np.zeros(3), np.array([4.0, 0, 0]), np.array([0, 3.0, 0]), _flat(8, 8, 40)),  # floor
        Face(np.array([0.0, 3.0, 0]), np.array([4.0, 0, 0]), np.array([0, 0, 2.5]), _flat(8, 8, 80)),  # wall
        Face(np.zeros(3), np.array([0, 3.0, 0]), np.array([0, 0, 2.5]), _flat(8, 8, 120)),  # wall x=0
    ]
    objs = [
        SceneObject(1, "box a", np.array([2.0, 2.0, 0.5]), np.array([0.4, 0.3, 0.5]), 0.3, 0),
        SceneObject(2, "box b", np.array([2.1, 1.2, 0.4]), np.array([0.2, 0.2, 0.3]), -0.7, 1),
    ]
    for o in objs:
        faces += box_faces(o.center, o.size, o.yaw, [_flat(4, 4, 200)] * 6, obj=o.obj_id, shade=False)
    return Scene(np.array([4.0, 3.0, 2.5]), faces, objs, [])


def _brute_force(
    scene: Scene, K: np.ndarray, c2w: np.ndarray, W: int, H: int
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit per pixel over all faces (float64, no culling): z-depth and object id."""
    jj, ii = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    d_cam = np.stack([(jj - K[0, 2]) / K[0, 0], (ii - K[1, 2]) / K[1, 1], np.ones_like(jj)], -1)
    d = d_cam @ c2w[:3, :3].T
    o = c2w[:3, 3]
    best = np.full((H, W), np.inf)
    ids = np.zeros((H, W), int)
    for f in scene.faces:
        n = np.cross(f.u, f.v)
        denom = d @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((f.origin - o) @ n) / denom
        p = o + t[..., None] * d - f.origin
        # solve p = s u + t v in the face plane with the Gram matrix
        G = np.array([[f.u @ f.u, f.u @ f.v], [f.u @ f.v, f.v @ f.v]])
        st = np.linalg.solve(G, np.stack([p @ f.u, p @ f.v], -1).reshape(-1, 2).T).T.reshape(H, W, 2)
        inside = (t > 0.05) & (st[..., 0] >= 0) & (st[..., 0] <= 1) & (st[..., 1] >= 0) & (st[..., 1] <= 1)
        closer = inside & (t < best)
        best[closer] = t[closer]
        ids[closer] = f.obj
    return best, ids


def test_renderer_matches_brute_force_ray_casting() -> None:
    scene = _scene()
    W, H = 96, 64
    K = intrinsics_from_hfov(W, H, 75.0)
    for cam, yaw, pitch, roll in [((1.0, 0.3, 1.5), 1.1, -0.45, 0.05), ((3.5, 0.5, 1.2), 2.2, -0.35, -0.1)]:
        c2w = np.eye(4)
        c2w[:3, :3] = look_rotation(yaw, pitch, roll)
        c2w[:3, 3] = cam
        fr = Renderer(scene, K, W, H).render(c2w)
        z_ref, id_ref = _brute_force(scene, K, c2w, W, H)
        z_ref = np.where(np.isfinite(z_ref), z_ref, 0.0)  # the renderer stores 0 where nothing is hit
        # pixel centres within 1e-6 of a face edge may go either way in float32
        agree = fr.ids == id_ref
        assert agree.mean() > 0.995
        np.testing.assert_allclose(fr.depth[agree], z_ref[agree], rtol=1e-4)
        for ob in (1, 2):
            assert (fr.ids == ob).sum() == fr.stats.visible_px[ob]
            if fr.stats.visible_px[ob]:
                r, c = np.nonzero(fr.ids == ob)
                assert fr.stats.bbox[ob].tolist() == [c.min(), r.min(), c.max() + 1, r.max() + 1]
        # the id buffer's object pixels are exactly the pixels whose nearest hit is that object's box
        o = scene.objects[0]
        jj, ii = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
        zb = ray_box_depth(K, c2w, jj, ii, o.center, o.size, o.yaw)
        vis = np.isfinite(zb) & (np.abs(zb - z_ref) < 1e-9) & (z_ref > 0)
        assert ((fr.ids == 1) == vis).mean() > 0.995


def test_object_visible_fraction_drops_under_occlusion() -> None:
    """Box a seen past box b: fewer visible pixels than unoccluded area, and the full area is the
    shoelace area of its projected silhouette (>= visible count)."""
    scene = _scene()
    W, H = 160, 120
    K = intrinsics_from_hfov(W, H, 70.0)
    c2w = np.eye(4)
    eye = np.array([2.15, 0.2, 0.9])
    fwd = scene.objects[0].center - eye
    c2w[:3, :3] = look_rotation(np.arctan2(fwd[1], fwd[0]), np.arctan2(fwd[2], np.hypot(*fwd[:2])), 0.0)
    c2w[:3, 3] = eye
    fr = Renderer(scene, K, W, H).render(c2w)
    s = fr.stats
    assert s.visible_px[2] > 0
    assert 0 < s.visible_px[1] < 0.9 * s.full_area[1]
    scene_alone = Scene(scene.room, [f for f in scene.faces if f.obj != 2], scene.objects, [])
    alone = Renderer(scene_alone, K, W, H).render(c2w).stats
    assert alone.visible_px[1] > s.visible_px[1]
    assert abs(alone.visible_px[1] - alone.full_area[1]) <= 0.05 * alone.full_area[1]  # pixel count ~ area


def test_runs_of_hand_example() -> None:
    m = np.array([0, 1, 1, 0, 0, 1, 0, 1, 1, 1], bool)
    assert runs_of(m) == [(1, 2), (5, 5), (7, 9)]
    assert runs_of(np.zeros(4, bool)) == []
    assert runs_of(np.ones(3, bool)) == [(0, 2)]


def _vis_from_presence(present: np.ndarray) -> Visibility:
    n = len(present)
    px = np.zeros((n, 2), np.int64)
    px[:, 1] = np.where(present, 400, 0)
    area = np.zeros((n, 2))
    area[:, 1] = 400.0
    bbox = np.full((n, 2, 4), np.nan)
    bbox[present, 1] = [10, 10, 30, 30]
    return Visibility(px, area, bbox, np.zeros(n))


def test_select_query_takes_last_run_before_query_frame() -> None:
    present = np.zeros(40, bool)
    present[3:8] = True  # first sighting (visual crop candidates)
    present[20:26] = True  # last sighting
    qp = QueryParams(min_fraction=0.5, min_px=10, min_track=2, max_gap=10, crop_min_fraction=0.6)
    for seed in range(20):
        q = select_query(_vis_from_presence(present), 1, qp, np.random.default_rng(seed))
        assert q is not None
        assert q.track == (20, 25)
        assert 26 <= q.query_frame <= 35  # absent in between, at most max_gap frames later
        assert 3 <= q.crop_frame <= 7


def test_select_query_needs_a_crop_outside_the_track() -> None:
    present = np.zeros(30, bool)
    present[5:12] = True  # a single sighting: no frame left for the visual crop
    qp = QueryParams(min_fraction=0.5, min_px=10)
    assert select_query(_vis_from_presence(present), 1, qp, np.random.default_rng(0)) is None


def test_world_to_scan_inverts_the_evaluation_rz90() -> None:
    p = np.array([1.0, 2.0, 3.0])
    s = world_to_scan(p)
    np.testing.assert_allclose(s, [-2.0, 1.0, 3.0], atol=1e-15)  # Rz_90^T = rotation by +pi/2
    np.testing.assert_allclose(rz_90() @ s, p, atol=1e-15)


def test_image_motion_of_a_pure_yaw_turn() -> None:
    """Turning right by a small angle a moves the image content left by f * tan(a) at the centre."""
    K = intrinsics_from_hfov(960, 540, 80.0)
    a = np.deg2rad(5.0)
    c0, c1 = np.eye(4), np.eye(4)
    c0[:3, :3] = look_rotation(0.0, 0.0, 0.0)
    c1[:3, :3] = look_rotation(-a, 0.0, 0.0)  # yaw is counter-clockwise from above: -a turns right
    m = image_motion(K, c0, c1)
    np.testing.assert_allclose(m, [-K[0, 0] * np.tan(a), 0.0], atol=1e-9)


def test_difficulty_presets_scale_objects_and_distractors() -> None:
    from eagle_cli.synth.generate import SynthOptions, make_scene

    scenes = {d: make_scene(SynthOptions(difficulty=d, seed=4), 0) for d in ("easy", "hard")}
    for d, n_look in (("easy", 1), ("hard", 3)):
        sc = scenes[d]
        for t in (o for o in sc.objects if o.is_target):
            group = [o for o in sc.objects if o.group == t.group and not o.is_target]
            assert len(group) <= n_look
            for o in group:  # look-alikes share the title and the size up to +-10 %
                assert o.title == t.title
                np.testing.assert_array_less(np.abs(o.size / t.size - 1), 0.1 + 1e-9)
    n_easy = sum(1 for o in scenes["easy"].objects if not o.is_target and o.group >= 0)
    n_hard = sum(1 for o in scenes["hard"].objects if not o.is_target and o.group >= 0)
    assert n_hard > n_easy
