"""`vggt` geometry: VGGT-1B in one feed-forward pass over a clip's selected frames (the paper's choice).

UNTESTED here: the project machines have neither the `vggt` package nor its weights, so this path has
never been run; it is kept thin and follows VGGT's documented conventions (reference/eagle-method.md):
- input: RGB in [0, 1], width `vggt_image_size` (518, a multiple of 14), height a multiple of 14;
- extrinsics: OpenCV camera-from-world (3x4), first frame = world -> c2w = inverse;
- intrinsics: principal point at the image centre, at the network resolution -> scaled to original;
- depth: positive, not metric (the Sim(3) alignment fixes the scale); `depth_conf` = 1 + exp(x) >= 1,
  turned into the uncertainty tau = 1 / depth_conf in (0, 1] (our choice; g_conf = exp(-zeta tau)).
Install: `pip install git+https://github.com/facebookresearch/vggt` (pulls torch; on the CPU-only project
machines use a CPU torch build) and download the VGGT-1B checkpoint (`model.pt`) to a local path given
by `--vggt-weights`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from eagle_cli.config import VQ3DConfig
from eagle_cli.errors import DependencyError, InputError
from eagle_cli.geometry.camera import closed_form_inverse_se3, scale_intrinsics
from eagle_cli.vq3d.colmap import FrameLoader, select_sfm_frames
from eagle_cli.vq3d.geometry import ClipGeometry, DenseDepth

INSTALL_HINT = (
    "--geometry vggt needs the `vggt` package and a local VGGT-1B checkpoint: "
    "pip install git+https://github.com/facebookresearch/vggt, download model.pt, and pass "
    "--vggt-weights /path/to/model.pt (or use --geometry given|colmap)"
)


def require_vggt(weights: str | Path | None):
    """The `vggt` model class and pose decoder, once the package and the checkpoint `weights` are known
    to be there (else a DependencyError / InputError with the install hint)."""
    try:
        from vggt.models.vggt import VGGT  # type: ignore[import-not-found]
        from vggt.utils.pose_enc import pose_encoding_to_extri_intri  # type: ignore[import-not-found]
    except ImportError:
        raise DependencyError(f"the `vggt` package is not installed. {INSTALL_HINT}") from None
    if weights is None:
        raise DependencyError(f"no --vggt-weights given. {INSTALL_HINT}")
    if not Path(weights).is_file():
        raise InputError(f"{weights}: VGGT checkpoint not found")
    return VGGT, pose_encoding_to_extri_intri


class _SparseFrames:
    """(N, H, W) view over depth maps known only on the selected frames (others empty)."""

    def __init__(self, maps: dict[int, np.ndarray], n: int, shape: tuple[int, int]) -> None:
        self.maps, self.n, self.shape = maps, n, shape

    def __getitem__(self, i: int) -> np.ndarray:
        return self.maps.get(int(i), np.zeros(self.shape, np.float32))


def vggt_geometry(
    clip_uid: str,
    num_frames: int,
    queries: Sequence[tuple[Sequence[int], int]],
    load_frames: FrameLoader,
    weights: str | Path | None,
    cfg: VQ3DConfig,
    device: str = "cpu",
) -> ClipGeometry:
    VGGT, pose_encoding_to_extri_intri = require_vggt(weights)
    import torch

    sel_cfg = cfg.colmap.model_copy(update={"max_frames": cfg.vggt_max_frames})
    frames = select_sfm_frames(num_frames, queries, sel_cfg)
    images, (W, H) = load_frames(frames)
    side = cfg.vggt_image_size
    h_net = int(round(H * side / W / 14)) * 14
    batch = np.stack([cv2.resize(im, (side, h_net), interpolation=cv2.INTER_AREA) for im in images])
    x = torch.from_numpy(batch).permute(0, 3, 1, 2).float().div(255.0).to(device)
    model = VGGT()
    model.load_state_dict(torch.load(weights, map_location="cpu"))
    model.eval().to(device)
    with torch.no_grad():
        out = model(x[None])
        extri, intri = pose_encoding_to_extri_intri(out["pose_enc"], x.shape[-2:])
    extri = extri[0].cpu().numpy()  # (S, 3, 4) camera-from-world
    intri = intri[0].cpu().numpy()  # (S, 3, 3) at network resolution
    depth = out["depth"][0, ..., 0].cpu().numpy()  # (S, h, w)
    conf = out["depth_conf"][0].cpu().numpy()  # (S, h, w), >= 1
    c2w = np.tile(np.eye(4), (num_frames, 1, 1))
    K = np.zeros((num_frames, 3, 3))
    valid = np.zeros(num_frames, bool)
    dmaps: dict[int, np.ndarray] = {}
    umaps: dict[int, np.ndarray] = {}
    sx, sy = side / W, h_net / H
    for k, f in enumerate(frames):
        w2c = np.eye(4)
        w2c[:3, :4] = extri[k]
        c2w[f] = closed_form_inverse_se3(w2c)
        K[f] = scale_intrinsics(intri[k], 1 / sx, 1 / sy)
        valid[f] = True
        dmaps[f] = cv2.resize(depth[k], (W, H), interpolation=cv2.INTER_NEAREST)
        umaps[f] = cv2.resize(1.0 / conf[k], (W, H), interpolation=cv2.INTER_NEAREST)
    K[~valid] = K[valid][0]
    return ClipGeometry(
        clip_uid,
        "vggt",
        (W, H),
        K,
        c2w,
        valid,
        DenseDepth(_SparseFrames(dmaps, num_frames, (H, W)), _SparseFrames(umaps, num_frames, (H, W))),
        info={"frames": frames, "untested": True},
    )
