"""Config files of the older layout still load: flat `vq3d.colmap_*`, `vq3d.lam`, `schedule.num_threads`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from eagle_cli.config import EagleConfig, current_key
from eagle_cli.errors import InputError
from eagle_cli.vq2d.records import config_hash


def old_layout(cfg: EagleConfig) -> dict:
    """`cfg` dumped as the previous layout wrote it (written out by hand from that layout, not by the
    upgrade code): colmap fields flat in vq3d with a `colmap_` prefix, lam in vq3d, threads in schedule."""
    data = cfg.model_dump(mode="json")
    colmap = data["vq3d"].pop("colmap")
    data["vq3d"].update({f"colmap_{k}": v for k, v in colmap.items()})
    data["vq3d"]["lam"] = data["fusion"].pop("lam")
    data["schedule"]["num_threads"] = data["runner"].pop("torch_threads")
    return data


def test_an_old_layout_file_loads_to_the_same_config(tmp_path: Path) -> None:
    cfg = EagleConfig().with_overrides(
        ["fusion.lam=0.7", "vq3d.colmap.max_frames=40", "runner.torch_threads=3"]
    )
    old = old_layout(cfg)
    assert "colmap_max_frames" in old["vq3d"] and "lam" not in old["fusion"]
    path = tmp_path / "old.json.config.json"
    path.write_text(json.dumps({"config_hash": "x", "config": old}))
    loaded = EagleConfig.from_dict(json.loads(path.read_text()))
    assert loaded == cfg
    assert (loaded.fusion.lam, loaded.vq3d.colmap.max_frames, loaded.runner.torch_threads) == (0.7, 40, 3)


def test_old_set_keys_still_work() -> None:
    cfg = EagleConfig().with_overrides(["vq3d.colmap_threads=2", "vq3d.lam=0.55", "schedule.num_threads=4"])
    assert (cfg.vq3d.colmap.threads, cfg.fusion.lam, cfg.runner.torch_threads) == (2, 0.55, 4)
    assert current_key("vq3d.colmap_image_side") == "vq3d.colmap.image_side"
    assert current_key("amm.capacity") == "amm.capacity"


def test_a_key_given_both_ways_keeps_the_current_spelling() -> None:
    data = {"vq3d": {"colmap_threads": 3, "colmap": {"threads": 2}}, "fusion": {"lam": 0.5}}
    data["vq3d"]["lam"] = 0.9
    cfg = EagleConfig.from_dict(data)
    assert cfg.vq3d.colmap.threads == 2 and cfg.fusion.lam == 0.5


def test_an_unknown_old_style_key_is_still_an_error() -> None:
    with pytest.raises(InputError) as e:
        EagleConfig.from_dict({"vq3d": {"colmap_no_such_option": 1}})
    assert "vq3d.colmap.no_such_option" in str(e.value.problems[0].path)


def test_thread_counts_are_outside_the_config_hash_and_lam_is_inside() -> None:
    base = EagleConfig()
    assert config_hash(base.with_overrides(["runner.torch_threads=4"])) == config_hash(base)
    assert config_hash(base.with_overrides(["runner.workers=2"])) == config_hash(base)
    assert config_hash(base.with_overrides(["fusion.lam=0.7"])) != config_hash(base)
