"""Synthetic indoor scenes: a textured room, furniture boxes, target objects and distractors.

World frame: metres, z up, the room spans [0, Lx] x [0, Ly] x [0, Lz]. Every surface is a planar
parallelogram `Face` P(s, t) = O + s U + t V, (s, t) in [0, 1]^2, whose texture row 0 lies at t = 1.
Objects are boxes rotated about z (yaw), resting on a support surface.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from eagle_cli.synth import textures as tx

LIGHT_DIR = np.array([0.35, 0.25, 0.9]) / np.linalg.norm([0.35, 0.25, 0.9])


@dataclass
class Face:
    """One textured planar quad. `obj` = 0 for static scene, k >= 1 for object k (id buffer value)."""

    origin: np.ndarray  # (3,)
    u: np.ndarray  # (3,) edge, s direction
    v: np.ndarray  # (3,) edge, t direction
    texture: np.ndarray  # (th, tw, 3) uint8, row 0 at t = 1
    obj: int = 0
    two_sided: bool = False

    @property
    def normal(self) -> np.ndarray:
        n = np.cross(self.u, self.v)
        return n / np.linalg.norm(n)


@dataclass
class SceneObject:
    """A box-shaped object with exact 3D truth (world frame)."""

    obj_id: int  # value in the id buffer (>= 1)
    title: str
    center: np.ndarray  # (3,) box centre, world
    size: np.ndarray  # (3,) full extents along the box's own x, y, z
    yaw: float  # rotation about world z, radians
    group: int  # objects of one look-alike group share shape (and, with difficulty, colours)
    is_target: bool = False

    def rotation(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def corners(self) -> np.ndarray:
        """(8, 3) world corners."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
        return self.center + (signs * self.size / 2.0) @ self.rotation().T


@dataclass
class Scene:
    room: np.ndarray  # (3,) Lx, Ly, Lz
    faces: list[Face]
    objects: list[SceneObject]
    obstacles: list[tuple[float, float, float, float]]  # xy footprints (x0, y0, x1, y1) the camera avoids
    surfaces: list[tuple[np.ndarray, np.ndarray, float]] = field(default_factory=list)  # (centre, half, z)

    def object(self, obj_id: int) -> SceneObject:
        return self.objects[obj_id - 1]


@dataclass(frozen=True)
class SceneParams:
    """Difficulty-dependent scene knobs (see config.SynthConfig presets)."""

    object_scale: float = 1.0
    distractors_per_target: int = 2
    distractor_similarity: float = 0.5  # 0: unrelated look, 1: same colours/pattern, different label only
    clutter_objects: int = 6
    occluders_per_target: int = 1
    texel_per_m_room: float = 160.0
    texel_per_m_object: float = 700.0


# (title, (w, d, h) metres): box-like everyday things
OBJECT_TYPES: list[tuple[str, tuple[float, float, float]]] = [
    ("cereal box", (0.19, 0.07, 0.28)),
    ("book", (0.16, 0.03, 0.23)),
    ("tissue box", (0.23, 0.12, 0.09)),
    ("mug", (0.09, 0.09, 0.10)),
    ("spice jar", (0.05, 0.05, 0.11)),
    ("remote control", (0.05, 0.18, 0.025)),
    ("shoe box", (0.30, 0.19, 0.11)),
    ("speaker", (0.10, 0.10, 0.17)),
    ("lunch box", (0.20, 0.14, 0.08)),
    ("pencil case", (0.21, 0.06, 0.06)),
    ("milk carton", (0.07, 0.07, 0.20)),
    ("toy block", (0.08, 0.08, 0.08)),
    ("board game", (0.30, 0.30, 0.07)),
    ("water bottle", (0.07, 0.07, 0.24)),
    ("phone", (0.075, 0.15, 0.01)),
    ("soap bottle", (0.07, 0.05, 0.18)),
]

# tall things that hide part of a nearby target from some viewpoints
OCCLUDER_TYPES: list[tuple[str, tuple[float, float, float]]] = [
    ("vase", (0.12, 0.12, 0.32)),
    ("stack of books", (0.22, 0.16, 0.26)),
    ("storage box", (0.30, 0.22, 0.22)),
    ("lamp base", (0.14, 0.14, 0.38)),
]


def _lambert(n: np.ndarray, ambient: float = 0.55) -> float:
    return ambient + (1.0 - ambient) * max(0.0, float(n @ LIGHT_DIR))


def box_faces(
    center: np.ndarray,
    size: np.ndarray,
    yaw: float,
    face_textures: list[np.ndarray],
    obj: int = 0,
    shade: bool = True,
) -> list[Face]:
    """Six outward-facing faces of a yawed box; textures ordered +x, -x, +y, -y, top, bottom.

    Vertical faces have V = up, so texture rows run top to bottom on screen.
    """
    c, s = np.cos(yaw), np.sin(yaw)
    ax, ay, az = np.array([c, s, 0.0]), np.array([-s, c, 0.0]), np.array([0.0, 0.0, 1.0])
    hx, hy, hz = np.asarray(size, float) / 2.0
    ctr = np.asarray(center, float)
    specs = [
        (ctr + hx * ax - hy * ay - hz * az, 2 * hy * ay, 2 * hz * az),
        (ctr - hx * ax + hy * ay - hz * az, -2 * hy * ay, 2 * hz * az),
        (ctr + hy * ay + hx * ax - hz * az, -2 * hx * ax, 2 * hz * az),
        (ctr - hy * ay - hx * ax - hz * az, 2 * hx * ax, 2 * hz * az),
        (ctr - hx * ax - hy * ay + hz * az, 2 * hx * ax, 2 * hy * ay),
        (ctr - hx * ax - hy * ay - hz * az, 2 * hy * ay, 2 * hx * ax),
    ]
    faces = []
    for (o, u, v), tex in zip(specs, face_textures, strict=True):
        f = Face(o, u, v, tex, obj)
        if shade:
            f.texture = tx.shade_texture(tex, _lambert(f.normal))
        faces.append(f)
    return faces


def _tex_size(extent_u: float, extent_v: float, density: float, cap: int = 1024) -> tuple[int, int]:
    return (int(np.clip(extent_v * density, 4, cap)), int(np.clip(extent_u * density, 4, cap)))


def _furniture_texture(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    kind = int(rng.integers(3))
    if kind == 0:
        return tx.wood(rng, h, w, tx.random_color(rng, (0.35, 0.7), (0.35, 0.75), hue=rng.uniform(0.04, 0.1)))
    if kind == 1:
        return tx.plaster(rng, h, w, tx.random_color(rng, (0.05, 0.4), (0.5, 0.95)))
    return tx.fabric(rng, h, w, tx.random_color(rng, (0.2, 0.6), (0.3, 0.7)))


def furniture_box(
    rng: np.random.Generator,
    center: np.ndarray,
    size: np.ndarray,
    yaw: float,
    density: float,
    tex: np.ndarray | None = None,
) -> list[Face]:
    """A furniture piece: all faces cut from one texture so the piece looks like one material."""
    sx, sy, sz = size
    base = tex if tex is not None else _furniture_texture(rng, 256, 256)
    dims = [(sy, sz), (sy, sz), (sx, sz), (sx, sz), (sx, sy), (sy, sx)]
    texs = []
    for eu, ev in dims:
        th, tw = _tex_size(eu, ev, density, cap=512)
        texs.append(_crop_resize(base, th, tw))
    return box_faces(center, size, yaw, texs)


def _crop_resize(tex: np.ndarray, th: int, tw: int) -> np.ndarray:
    import cv2

    return cv2.resize(tex, (tw, th), interpolation=cv2.INTER_AREA if tw < tex.shape[1] else cv2.INTER_LINEAR)


@dataclass
class _Appearance:
    base: tx.Color
    accent: tx.Color
    pattern: int
    pattern_scale: int


def _object_textures(
    rng: np.random.Generator, size: np.ndarray, look: _Appearance, label_seed: int, density: float
) -> list[np.ndarray]:
    """Textures for a box object's six faces: patterned body, a brand label on the four sides."""
    sx, sy, sz = size
    dims = [(sy, sz), (sy, sz), (sx, sz), (sx, sz), (sx, sy), (sy, sx)]
    lrng = np.random.default_rng(label_seed)
    palette = [look.accent, tx.random_color(lrng), (245, 245, 240), (20, 20, 25)]
    out = []
    for k, (eu, ev) in enumerate(dims):
        th, tw = _tex_size(eu, ev, density, cap=256)
        if look.pattern == 0:
            t = tx.plaster(rng, th, tw, look.base)
        elif look.pattern == 1:
            t = tx.stripes(rng, th, tw, look.base, look.accent, max(2, look.pattern_scale), diagonal=True)
        elif look.pattern == 2:
            t = tx.dots(rng, th, tw, look.base, look.accent, max(4, 2 * look.pattern_scale))
        else:
            t = tx.tiles(rng, th, tw, look.base, look.accent, max(3, 2 * look.pattern_scale))
        if k < 4:
            t = tx.logo(lrng, t, palette, n_shapes=int(lrng.integers(3, 7)))
        out.append(t)
    return out


def _random_look(rng: np.random.Generator) -> _Appearance:
    base = tx.random_color(rng)
    accent = tx.random_color(rng)
    return _Appearance(base, accent, int(rng.integers(4)), int(rng.integers(3, 9)))


def _similar_look(rng: np.random.Generator, look: _Appearance, similarity: float) -> _Appearance:
    """A distractor's look: with probability `similarity` keep colours and pattern, else random."""
    new = _random_look(rng)
    keep_colors = rng.random() < similarity
    keep_pattern = rng.random() < similarity
    base = look.base if keep_colors else new.base
    accent = look.accent if keep_colors else new.accent
    if keep_colors:  # small hue/brightness jitter so no two instances are pixel-identical
        base = tuple(int(np.clip(c + rng.integers(-12, 13), 0, 255)) for c in base)  # type: ignore[assignment]
    return _Appearance(
        base,
        accent,
        look.pattern if keep_pattern else new.pattern,
        look.pattern_scale if keep_pattern else new.pattern_scale,
    )


def _room_faces(rng: np.random.Generator, L: np.ndarray, density: float) -> list[Face]:
    Lx, Ly, Lz = L
    ex, ey, ez = np.eye(3)
    floor_kind = int(rng.integers(2))
    th, tw = _tex_size(Lx, Ly, density, cap=1536)
    if floor_kind == 0:
        floor = tx.wood(
            rng, th, tw, tx.random_color(rng, (0.35, 0.7), (0.35, 0.7), hue=rng.uniform(0.04, 0.1))
        )
    else:
        floor = tx.tiles(
            rng,
            th,
            tw,
            tx.random_color(rng, (0.0, 0.3), (0.5, 0.9)),
            tx.random_color(rng, (0.0, 0.3), (0.4, 0.8)),
            tile=int(rng.integers(24, 64)),
        )
    wall_color = tx.random_color(rng, (0.05, 0.35), (0.6, 0.95))
    faces = [Face(np.zeros(3), Lx * ex, Ly * ey, floor)]
    ct = tx.plaster(rng, *_tex_size(Ly, Lx, density / 3, cap=512), (235, 235, 230))
    faces.append(Face(np.array([0.0, 0.0, Lz]), Ly * ey, Lx * ex, ct))
    walls = [
        (np.array([Lx, 0.0, 0.0]), -Lx * ex),
        (np.array([0.0, Ly, 0.0]), Lx * ex),
        (np.zeros(3), Ly * ey),
        (np.array([Lx, Ly, 0.0]), -Ly * ey),
    ]
    for o, u in walls:
        w_len = float(np.linalg.norm(u))
        tex = tx.plaster(rng, *_tex_size(w_len, Lz, density / 2, cap=1024), wall_color)
        tex = tx.vertical_gradient(tex, 1.0, 0.75)
        faces.append(Face(o, u, Lz * ez, tex))
    for f in faces:
        f.texture = tx.shade_texture(f.texture, _lambert(f.normal, ambient=0.75))
    return faces


def _wall_decor(rng: np.random.Generator, L: np.ndarray, density: float, n: int) -> list[Face]:
    """Posters, pictures and a door: one-sided quads 4 mm in front of the walls."""
    Lx, Ly, Lz = L
    ez = np.array([0.0, 0.0, 1.0])
    walls = [
        (np.array([Lx, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]), Lx, np.array([0.0, 1.0, 0.0])),
        (np.array([0.0, Ly, 0.0]), np.array([1.0, 0.0, 0.0]), Lx, np.array([0.0, -1.0, 0.0])),
        (np.zeros(3), np.array([0.0, 1.0, 0.0]), Ly, np.array([1.0, 0.0, 0.0])),
        (np.array([Lx, Ly, 0.0]), np.array([0.0, -1.0, 0.0]), Ly, np.array([-1.0, 0.0, 0.0])),
    ]
    faces = []
    for k in range(n):
        o, d, length, inward = walls[k % 4]
        door = k == 0
        w = 0.9 if door else rng.uniform(0.4, 1.2)
        h = 2.05 if door else rng.uniform(0.3, 0.9)
        a = rng.uniform(0.3, max(0.35, length - w - 0.3))
        z0 = 0.0 if door else rng.uniform(1.1, max(1.15, Lz - h - 0.2))
        origin = o + a * d + z0 * ez + 0.004 * inward
        th, tw = _tex_size(w, h, density * 1.5, cap=512)
        if door:
            tex = tx.wood(rng, th, tw, tx.random_color(rng, (0.3, 0.6), (0.3, 0.6), hue=0.07))
        else:
            tex = tx.plaster(rng, th, tw, tx.random_color(rng))
            tx.logo(rng, tex, [tx.random_color(rng) for _ in range(4)], n_shapes=int(rng.integers(5, 12)))
            tex[:3] = tex[-3:] = 30
            tex[:, :3] = tex[:, -3:] = 30
        f = Face(origin, w * d, h * ez, tex)
        f.texture = tx.shade_texture(tex, _lambert(f.normal, ambient=0.75))
        faces.append(f)
    return faces


def _place_furniture(
    rng: np.random.Generator, L: np.ndarray, density: float
) -> tuple[list[Face], list[tuple[float, float, float, float]], list[tuple[np.ndarray, np.ndarray, float]]]:
    """Cabinets and shelves along walls, a table in the middle. Returns faces, xy obstacles and
    support surfaces (centre xy, half extents xy, top z) on which objects are placed."""
    Lx, Ly, _ = L
    faces: list[Face] = []
    obstacles: list[tuple[float, float, float, float]] = []
    surfaces: list[tuple[np.ndarray, np.ndarray, float]] = []
    top_faces: list[int] = []
    floor_prints: list[tuple[float, float, float, float]] = []

    def add_box(
        cx: float,
        cy: float,
        sx: float,
        sy: float,
        z0: float,
        sz: float,
        tex: np.ndarray | None = None,
        surface: bool = False,
        obstacle: bool = True,
    ) -> None:
        faces.extend(
            furniture_box(rng, np.array([cx, cy, z0 + sz / 2]), np.array([sx, sy, sz]), 0.0, density, tex)
        )
        if obstacle:
            obstacles.append((cx - sx / 2, cy - sy / 2, cx + sx / 2, cy + sy / 2))
        if surface:
            surfaces.append((np.array([cx, cy]), np.array([sx / 2 - 0.04, sy / 2 - 0.04]), z0 + sz))
            top_faces.append(len(faces) - 2)  # box_faces order: +x, -x, +y, -y, top, bottom
        if z0 == 0.0:
            floor_prints.append((cx, cy, sx, sy))

    # cabinets / counters along the y = 0 and y = Ly walls
    for wall_y, sign in ((0.0, 1.0), (Ly, -1.0)):
        x = rng.uniform(0.2, 0.6)
        while x < Lx - 1.0:
            w = rng.uniform(0.8, 1.6)
            if x + w > Lx - 0.2:
                break
            if rng.random() < 0.75:
                d = rng.uniform(0.4, 0.6)
                h = rng.uniform(0.75, 1.0)
                add_box(x + w / 2, wall_y + sign * d / 2, w, d, 0.0, h, surface=True)
            x += w + rng.uniform(0.3, 1.2)
    # a shelving unit against the x = 0 wall: side panels and three boards
    depth, width = 0.35, rng.uniform(0.9, 1.3)
    cy = rng.uniform(width / 2 + 0.8, Ly - width / 2 - 0.8)
    shelf_tex = _furniture_texture(rng, 256, 256)
    for sy_ in (-1, 1):
        add_box(depth / 2, cy + sy_ * (width / 2 - 0.01), depth, 0.02, 0.0, 1.7, shelf_tex, obstacle=False)
    for zb in (0.35, 0.85, 1.3):
        add_box(depth / 2, cy, depth, width - 0.04, zb - 0.02, 0.02, shelf_tex, surface=True, obstacle=False)
    add_box(0.01, cy, 0.02, width, 0.0, 1.7, shelf_tex, obstacle=False)  # back panel
    obstacles.append((0.0, cy - width / 2, depth, cy + width / 2))
    # a table in the middle, with legs (occluders seen from low angles)
    tw, td = rng.uniform(1.0, 1.6), rng.uniform(0.6, 0.9)
    tcx = Lx / 2 + rng.uniform(-0.3, 0.3) * Lx / 4
    tcy = Ly / 2 + rng.uniform(-0.3, 0.3) * Ly / 4
    th = rng.uniform(0.72, 0.78)
    table_tex = _furniture_texture(rng, 256, 256)
    add_box(tcx, tcy, tw, td, th - 0.04, 0.04, table_tex, surface=True)
    for lx in (-1, 1):
        for ly in (-1, 1):
            add_box(
                tcx + lx * (tw / 2 - 0.05),
                tcy + ly * (td / 2 - 0.05),
                0.05,
                0.05,
                0.0,
                th - 0.04,
                table_tex,
                obstacle=False,
            )
    # a low box (crate / ottoman) as floor-level occluder and surface
    if Lx > 4.0:
        add_box(
            Lx - 0.5,
            Ly / 2 + rng.uniform(-0.5, 0.5),
            rng.uniform(0.4, 0.6),
            rng.uniform(0.5, 0.9),
            0.0,
            rng.uniform(0.35, 0.5),
            surface=True,
        )
    return faces, obstacles, surfaces, top_faces, floor_prints


def bake_contact_shadow(
    face: Face, center_xy: np.ndarray, size_xy: np.ndarray, yaw: float, strength: float, blur_m: float
) -> None:
    """Darken a horizontal face's texture under a footprint (soft contact shadow / ambient occlusion).

    The footprint (a yawed rectangle, grown by 10%) is mapped to texel coordinates with the face's
    orthogonal edges, blurred by `blur_m` metres, and multiplied in: texture *= 1 - strength * mask.
    """
    import cv2

    th, tw = face.texture.shape[:2]
    c, s_ = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s_], [s_, c]])
    half = 0.55 * np.asarray(size_xy, float)
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half @ R.T + center_xy
    rel = np.concatenate([corners, np.full((4, 1), face.origin[2])], 1) - face.origin
    s = rel @ face.u / (face.u @ face.u)
    t = rel @ face.v / (face.v @ face.v)
    pts = np.stack([s * tw, (1 - t) * th], 1)
    mask = np.zeros((th, tw), np.float32)
    cv2.fillConvexPoly(mask, np.round(pts * 16).astype(np.int32), 1.0, lineType=cv2.LINE_AA, shift=4)
    sigma = max(0.5, blur_m * tw / float(np.linalg.norm(face.u)))
    mask = cv2.GaussianBlur(mask, (0, 0), sigma)
    face.texture = (face.texture.astype(np.float32) * (1.0 - strength * mask)[..., None]).astype(np.uint8)


def _overlaps(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def build_scene(rng: np.random.Generator, params: SceneParams, num_targets: int) -> Scene:
    """A room with furniture, `num_targets` target objects, their look-alike distractors and clutter."""
    L = np.array([rng.uniform(4.5, 7.0), rng.uniform(4.0, 6.0), rng.uniform(2.5, 2.9)])
    faces = _room_faces(rng, L, params.texel_per_m_room)
    faces += _wall_decor(rng, L, params.texel_per_m_room, n=int(rng.integers(4, 7)))
    ff, obstacles, surfaces, top_local, floor_prints = _place_furniture(rng, L, params.texel_per_m_room)
    top_faces = [len(faces) + i for i in top_local]
    faces += ff
    for cx, cy, sx, sy in floor_prints:  # faces[0] is the floor
        bake_contact_shadow(faces[0], np.array([cx, cy]), np.array([sx, sy]), 0.0, 0.35, 0.06)

    objects: list[SceneObject] = []
    placed: list[tuple[int, tuple[float, float, float, float]]] = []  # (surface index, xy footprint)
    type_idx = rng.permutation(len(OBJECT_TYPES))

    def place(
        title: str,
        size: np.ndarray,
        look: _Appearance,
        group: int,
        is_target: bool,
        near: tuple[int, np.ndarray] | None = None,
    ) -> bool:
        for _ in range(60):
            si = int(rng.integers(len(surfaces))) if near is None else near[0]
            c, half, ztop = surfaces[si]
            yaw = float(rng.uniform(-np.pi, np.pi))
            r = 0.5 * float(np.hypot(size[0], size[1]))
            if half[0] < r or half[1] < r:
                continue
            if near is None:
                xy = c + rng.uniform(-1, 1, 2) * (half - r)
            else:  # an occluder: on the same surface, close to the target
                xy = np.clip(near[1] + rng.uniform(-0.3, 0.3, 2), c - (half - r), c + (half - r))
            fp = (xy[0] - r, xy[1] - r, xy[0] + r, xy[1] + r)
            if any(s == si and _overlaps(fp, q) for s, q in placed):
                continue
            obj_id = len(objects) + 1
            center = np.array([xy[0], xy[1], ztop + size[2] / 2 + 1e-4])
            texs = _object_textures(rng, size, look, int(rng.integers(2**31)), params.texel_per_m_object)
            faces.extend(box_faces(center, size, yaw, texs, obj=obj_id))
            bake_contact_shadow(faces[top_faces[si]], xy, size[:2], yaw, 0.45, 0.015)
            objects.append(SceneObject(obj_id, title, center, size, yaw, group, is_target))
            placed.append((si, fp))
            return True
        return False

    group = 0
    for k in range(num_targets):
        title, dims = OBJECT_TYPES[int(type_idx[k % len(type_idx)])]
        base_size = np.array(dims) * params.object_scale * rng.uniform(0.9, 1.15, 3)
        look = _random_look(rng)
        if place(title, base_size, look, group, True):
            tgt_surface, tgt_fp = placed[-1]
            tgt_xy = np.array([(tgt_fp[0] + tgt_fp[2]) / 2, (tgt_fp[1] + tgt_fp[3]) / 2])
            for _ in range(params.occluders_per_target):
                otitle, odims = OCCLUDER_TYPES[int(rng.integers(len(OCCLUDER_TYPES)))]
                osize = np.array(odims) * rng.uniform(0.85, 1.2, 3)
                place(otitle, osize, _random_look(rng), -1, False, near=(tgt_surface, tgt_xy))
        for _ in range(params.distractors_per_target):
            dsize = base_size * rng.uniform(0.9, 1.1, 3)
            place(title, dsize, _similar_look(rng, look, params.distractor_similarity), group, False)
        group += 1
    for k in range(params.clutter_objects):
        title, dims = OBJECT_TYPES[int(rng.integers(len(OBJECT_TYPES)))]
        size = np.array(dims) * params.object_scale * rng.uniform(0.8, 1.2, 3)
        place(title, size, _random_look(rng), group + k, False)
    return Scene(L, faces, objects, obstacles, surfaces)
