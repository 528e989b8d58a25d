"""Head-mounted camera trajectories: a smooth walk through free floor space, gaze that visits the
target objects several times (so they leave the view and come back), head jitter and fast turns.

Poses are camera-to-world 4x4 in the OpenCV camera convention (x right, y down, z forward), world z up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from eagle_cli.synth.scene import Scene


@dataclass(frozen=True)
class PathParams:
    fps: float = 5.0
    eye_height: float = 1.55
    walk_speed: tuple[float, float] = (0.35, 0.8)  # m/s
    wall_margin: float = 0.55
    obstacle_margin: float = 0.45
    segment_frames: tuple[int, int] = (6, 16)  # frames spent on one gaze point
    target_segment_frames: tuple[int, int] = (10, 24)  # longer looks at the targets
    fast_turn_prob: float = 0.3  # fraction of gaze changes made as a fast head turn
    jitter_deg: tuple[float, float, float] = (2.0, 2.0, 2.5)  # yaw, pitch, roll amplitude
    target_visits: int = 3


def intrinsics_from_hfov(width: int, height: int, hfov_deg: float) -> np.ndarray:
    """Pinhole K (pixel-corner coordinates) with square pixels and the principal point at the centre."""
    f = (width / 2.0) / np.tan(np.deg2rad(hfov_deg) / 2.0)
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


def look_rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Camera-to-world rotation (columns = camera x right, y down, z forward in world, z up).

    yaw about world z from +x, pitch positive looking up, roll about the optical axis.
    """
    cp, sp = np.cos(pitch), np.sin(pitch)
    f = np.array([cp * np.cos(yaw), cp * np.sin(yaw), sp])
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    d = np.cross(f, r)
    cr, sr = np.cos(roll), np.sin(roll)
    r2 = cr * r + sr * d
    d2 = -sr * r + cr * d
    return np.stack([r2, d2, f], 1)


def _free(p: np.ndarray, scene: Scene, pp: PathParams) -> bool:
    Lx, Ly, _ = scene.room
    m = pp.wall_margin
    if not (m <= p[0] <= Lx - m and m <= p[1] <= Ly - m):
        return False
    mo = pp.obstacle_margin
    return all(
        not (x0 - mo < p[0] < x1 + mo and y0 - mo < p[1] < y1 + mo) for x0, y0, x1, y1 in scene.obstacles
    )


def _segment_free(a: np.ndarray, b: np.ndarray, scene: Scene, pp: PathParams) -> bool:
    n = max(2, int(np.linalg.norm(b - a) / 0.05))
    return all(_free(a + (b - a) * k / n, scene, pp) for k in range(n + 1))


def _walk(scene: Scene, rng: np.random.Generator, num_frames: int, pp: PathParams) -> np.ndarray:
    """(N, 2) xy positions: waypoint chain through free space, resampled at a varying walking speed."""
    pts = [None]
    for _ in range(2000):
        p = rng.uniform([0, 0], scene.room[:2])
        if _free(p, scene, pp):
            pts = [p]
            break
    if pts[0] is None:  # tiny or crowded room: stand in the middle
        return np.tile(scene.room[:2] / 2, (num_frames, 1))
    speed = rng.uniform(*pp.walk_speed)
    need = num_frames * pp.walk_speed[1] / pp.fps + 1.0
    length = 0.0
    tries = 0
    while length < need and tries < 4000:
        tries += 1
        q = pts[-1] + rng.normal(0, 1.2, 2)
        if np.linalg.norm(q - pts[-1]) < 0.4 or not _segment_free(pts[-1], q, scene, pp):
            continue
        length += float(np.linalg.norm(q - pts[-1]))
        pts.append(q)
    P = np.array(pts)
    if len(P) < 2:
        return np.tile(P[0], (num_frames, 1))
    # Chaikin corner cutting keeps the path inside the hull of the free polyline and smooths it
    for _ in range(3):
        Q = 0.75 * P[:-1] + 0.25 * P[1:]
        Rr = 0.25 * P[:-1] + 0.75 * P[1:]
        P = np.concatenate([P[:1], np.stack([Q, Rr], 1).reshape(-1, 2), P[-1:]])
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    # speed varies (pauses while looking around, brisk walking)
    v = speed * (
        0.6 + 0.5 * np.sin(np.arange(num_frames) / pp.fps * rng.uniform(0.2, 0.6) + rng.uniform(0, 6.3))
    ).clip(0.05, None)
    s = np.concatenate([[0.0], np.cumsum(v[:-1] / pp.fps)])
    s = np.minimum(s, arc[-1])
    return np.stack([np.interp(s, arc, P[:, 0]), np.interp(s, arc, P[:, 1])], 1)


def gaze_schedule(
    scene: Scene, rng: np.random.Generator, num_frames: int, targets: list[int], pp: PathParams
) -> tuple[np.ndarray, np.ndarray]:
    """Gaze point per frame (N, 3) and a fast-turn flag per frame (N,).

    Each target is visited `target_visits` times, spread over the clip, interleaved with distractors,
    other objects and random room points, so targets leave the view and come back.
    """
    others = [o.obj_id for o in scene.objects if o.obj_id not in targets]
    n_seg_est = max(4, int(num_frames / np.mean(pp.segment_frames)))
    items: list[tuple[str, int]] = []
    for tid in targets:
        items += [("obj", tid)] * pp.target_visits
    while len(items) < n_seg_est:
        r = rng.random()
        if others and r < 0.5:
            items.append(("obj", int(others[int(rng.integers(len(others)))])))
        else:
            items.append(("room", -1))
    order = list(rng.permutation(len(items)))
    items = [items[i] for i in order]
    for i in range(1, len(items)):  # avoid two consecutive visits of the same target
        if items[i] == items[i - 1] and items[i][0] == "obj":
            j = (i + 2) % len(items)
            items[i], items[j] = items[j], items[i]
    gaze = np.zeros((num_frames, 3))
    fast = np.zeros(num_frames, bool)
    lens = np.array(
        [
            rng.integers(
                *(pp.target_segment_frames if (kind == "obj" and oid in targets) else pp.segment_frames)
            )
            for kind, oid in items
        ],
        float,
    )
    lens = np.maximum(2, np.round(lens * num_frames / lens.sum())).astype(int)
    f = 0
    for k, ((kind, oid), n) in enumerate(zip(items, lens, strict=True)):
        if kind == "obj":
            p = scene.object(oid).center + rng.normal(0, 0.05, 3)
        else:
            p = np.array(
                [
                    rng.uniform(0, scene.room[0]),
                    rng.uniform(0, scene.room[1]),
                    rng.uniform(0.3, scene.room[2] - 0.3),
                ]
            )
        end = num_frames if k == len(items) - 1 else min(num_frames, f + n)
        gaze[f:end] = p
        if f < num_frames and k > 0 and rng.random() < pp.fast_turn_prob:
            fast[f] = True
        f = end
        if f >= num_frames:
            break
    if f < num_frames:
        gaze[f:] = gaze[f - 1]
    return gaze, fast


def _smooth_noise(rng: np.random.Generator, n: int, fps: float) -> np.ndarray:
    """Head-like jitter in [-1, 1]-ish: a sum of sinusoids 0.1-1.5 Hz with random phases."""
    t = np.arange(n) / fps
    out = np.zeros(n)
    for _ in range(4):
        out += np.sin(2 * np.pi * rng.uniform(0.1, 1.5) * t + rng.uniform(0, 2 * np.pi))
    return out / 2.0


def _wrap(a: np.ndarray | float) -> np.ndarray | float:
    return (a + np.pi) % (2 * np.pi) - np.pi


def plan_camera_path(
    scene: Scene,
    rng: np.random.Generator,
    num_frames: int,
    targets: list[int],
    pp: PathParams = PathParams(),
    jitter_scale: float = 1.0,
) -> np.ndarray:
    """(N, 4, 4) camera-to-world poses for one clip."""
    xy = _walk(scene, rng, num_frames, pp)
    gaze, fast = gaze_schedule(scene, rng, num_frames, targets, pp)
    bob = 0.02 * np.sin(np.arange(num_frames) * rng.uniform(1.5, 2.5))
    z = pp.eye_height + rng.uniform(-0.1, 0.1) + bob
    pos = np.concatenate([xy, z[:, None]], 1)
    d = gaze - pos
    yaw_t = np.arctan2(d[:, 1], d[:, 0])
    pitch_t = np.arctan2(d[:, 2], np.linalg.norm(d[:, :2], axis=1))
    jy, jp, jr = (
        np.deg2rad(pp.jitter_deg[i]) * jitter_scale * _smooth_noise(rng, num_frames, pp.fps) for i in range(3)
    )
    yaw = np.zeros(num_frames)
    pitch = np.zeros(num_frames)
    yaw[0], pitch[0] = yaw_t[0], pitch_t[0]
    fast_left = 0
    for i in range(1, num_frames):
        if fast[i]:
            fast_left = 2
        # head follows the gaze target: fast turns close most of the gap within two frames
        alpha = 0.75 if fast_left > 0 else 0.35
        fast_left -= 1
        yaw[i] = yaw[i - 1] + alpha * _wrap(yaw_t[i] - yaw[i - 1])
        pitch[i] = pitch[i - 1] + alpha * (pitch_t[i] - pitch[i - 1])
    yaw = yaw + jy
    pitch = np.clip(pitch + jp, np.deg2rad(-70), np.deg2rad(60))
    c2w = np.zeros((num_frames, 4, 4))
    for i in range(num_frames):
        c2w[i, :3, :3] = look_rotation(yaw[i], pitch[i], jr[i])
        c2w[i, :3, 3] = pos[i]
        c2w[i, 3, 3] = 1.0
    return c2w
