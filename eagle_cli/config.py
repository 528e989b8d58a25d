"""One typed configuration for the whole pipeline, with the paper's defaults.

Every hyper-parameter lives here (not as scattered literals). A config loads from YAML or
TOML (`EagleConfig.from_file`), takes dotted overrides (`--set amm.capacity=30`), and is
saved next to every prediction file for reproducibility.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from eagle_cli.errors import InputError, Problem


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class PreprocessConfig(_Section):
    size: int = Field(448, description="letterbox side S (paper: 448)")
    blur_window: int = Field(100, description="rolling window (frames) for the blur rule (paper: 100)")
    blur_ratio: float = Field(
        0.35, description="flag a frame blurred if its Laplacian variance < ratio * window median"
    )
    blur_abs_threshold: float = Field(
        0.0, description="also flag frames whose Laplacian variance is below this absolute value (0 = off)"
    )
    jpeg_quality: int = Field(90, description="JPEG quality of cached 448 frames")


class BackboneConfig(_Section):
    name: Literal["fhog", "dinov2_vits14", "dinov2_vitb14"] = "fhog"
    weights: str | None = Field(None, description="local checkpoint in the official DINOv2 format")
    device: str = "cpu"


class MaskConfig(_Section):
    sam_weights: str | None = Field(None, description="SAM checkpoint; without it, GrabCut is used")
    sam_model_type: str = "vit_b"
    prompt_box_ratio: float = Field(2.0 / 3.0, description="prompt box side / crop side (paper appendix)")


class AMMConfig(_Section):
    enabled: bool = Field(True, description="False = ablation 'w/o O_AMM' (query sample only)")
    label_dim: int = Field(16, description="D, channels of the pseudo-label (LWL)")
    kernel_size: int = Field(3, description="K of sigma in R^{KxKxCxD}")
    n_init: int = 10
    n_update: int = 3
    reg_delta: float = Field(1e-2, description="delta, ridge weight on sigma")
    capacity: int = Field(50, description="O_MAX")
    admit_conf: float = Field(0.6, description="s_conf admission threshold")
    query_permanent: bool = Field(True, description="False = ablation 'Q0 -> phi' (query replaceable FIFO)")
    use_modulator: bool = Field(True, description="False = ablation 'w/o P' (binary mask label)")
    use_reweighting: bool = Field(True, description="False = ablation 'w/o W' (W = 1)")
    crop_area_ratios: tuple[float, ...] = Field((2.25, 1.44, 1.0), description="fallback chain")
    max_pad_fraction: float = 0.5
    augment_query: bool = True
    n_augment: int = Field(4, description="augmented copies of the query (flip, translate, blur)")


class GLMConfig(_Section):
    enabled: bool = Field(True, description="False = ablation 'w/o O_GLM' (no tracking branch memory)")
    filter_size: int = Field(4, description="DCF spatial size (DiMP: 4x4)")
    n_init: int = 10
    n_update: int = 3
    reg_lambda: float = Field(0.1, description="lambda in ||lambda c||^2")
    capacity: int = 50
    static_permanent: bool = Field(True, description="False = ablation 'Q0 -> phi' (query replaceable FIFO)")
    snapshot_scale: float = Field(1.5, description="isotropic scale of dynamic snapshots")
    label_sigma_factor: float = Field(0.25, description="Gaussian sigma / target size, in feature cells")
    high_response: float = Field(0.5, description="a frame 'responds' if its peak score >= this")
    history_fail_ratio: float = Field(0.6, description="re-learn from the static snapshot above this")


class FusionConfig(_Section):
    glm_weight: float = Field(0.5, description="weight-free fusion: weight of the normalised GLM map")
    mask_threshold: float = 0.5


class ScheduleConfig(_Section):
    dense_frames: int = Field(100, description="update every processed frame for the first N")
    sparse_every: int = Field(25, description="then update every N frames")
    revert_conf: float = Field(0.4, description="halt updates and revert below this global s_conf")
    scan: Literal["backward", "forward"] = "backward"


class PostprocessConfig(_Section):
    median_window: int = 5
    peak_ratio: float = Field(0.8, description="keep peaks above ratio * max")
    window_ratio: float = Field(0.7, description="grow the window while score >= ratio * peak")


class VQ3DConfig(_Section):
    lam: float = Field(0.6, description="lambda of P_lambda")
    zeta: float = Field(1.0, description="g_conf = exp(-zeta * tau)")
    min_views: int = 3
    weighting: Literal["fw", "last", "p_av", "p_lambda", "p_max", "s_conf", "egoloc"] = "fw"


class EagleConfig(_Section):
    method: Literal["eagle", "template"] = "eagle"
    preprocess: PreprocessConfig = PreprocessConfig()
    backbone: BackboneConfig = BackboneConfig()
    mask: MaskConfig = MaskConfig()
    amm: AMMConfig = AMMConfig()
    glm: GLMConfig = GLMConfig()
    fusion: FusionConfig = FusionConfig()
    schedule: ScheduleConfig = ScheduleConfig()
    postprocess: PostprocessConfig = PostprocessConfig()
    vq3d: VQ3DConfig = VQ3DConfig()
    seed: int = 0

    @classmethod
    def from_file(cls, path: str | Path) -> EagleConfig:
        path = Path(path)
        if not path.exists():
            raise InputError(f"{path}: config file not found")
        text = path.read_text(encoding="utf-8")
        try:
            if path.suffix == ".toml":
                import tomllib

                data = tomllib.loads(text)
            else:
                data = yaml.safe_load(text) or {}
        except Exception as exc:  # noqa: BLE001 - parser errors vary by format
            raise InputError(f"{path}: cannot parse config ({exc})") from None
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<config>") -> EagleConfig:
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            raise InputError(f"{source}: invalid config", _problems(exc, source)) from None

    def with_overrides(self, overrides: list[str]) -> EagleConfig:
        """Apply `section.key=value` overrides (value parsed as YAML: 0.5, true, [1, 2])."""
        data = self.model_dump()
        for item in overrides:
            if "=" not in item:
                raise InputError(f"--set {item!r}: expected section.key=value")
            key, raw = item.split("=", 1)
            node = data
            parts = key.strip().split(".")
            for p in parts[:-1]:
                if not isinstance(node.get(p), dict):
                    raise InputError(f"--set {item!r}: unknown config section {p!r}")
                node = node[p]
            if parts[-1] not in node:
                raise InputError(f"--set {item!r}: unknown config key {key!r}")
            node[parts[-1]] = yaml.safe_load(raw)
        return EagleConfig.from_dict(data, source="--set")

    def to_json(self) -> str:
        return json.dumps(self.model_dump(mode="json"), indent=2)


def _problems(exc: ValidationError, source: str) -> list[Problem]:
    return [
        Problem(source, ".".join(str(p) for p in e["loc"]), e["msg"], repr(e.get("input")))
        for e in exc.errors()
    ]
