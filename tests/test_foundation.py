"""Shared foundation: atomic writes, config overrides, letterbox round trip, CLI error handling."""

from __future__ import annotations

import json

import numpy as np
import pytest

from eagle_cli.cli.main import run_cli
from eagle_cli.config import EagleConfig
from eagle_cli.errors import InputError
from eagle_cli.geometry.letterbox import (
    boxes_letterbox_to_original,
    boxes_original_to_letterbox,
    letterbox_image,
    make_letterbox,
)
from eagle_cli.utils.io import atomic_path, atomic_write_json, read_json


def test_atomic_write_leaves_no_partial_file(tmp_path):
    target = tmp_path / "out.json"
    atomic_write_json(target, {"a": 1})
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("partial")
        raise RuntimeError("crash mid-write")
    assert json.loads(target.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_read_json_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"a": ')
    with pytest.raises(InputError) as ei:
        read_json(bad)
    assert "bad.json" in ei.value.render() and "line 1" in ei.value.render()
    with pytest.raises(InputError, match="not found"):
        read_json(tmp_path / "missing.json")


def test_config_defaults_and_overrides():
    cfg = EagleConfig()
    assert cfg.amm.capacity == 50 and cfg.amm.n_init == 10 and cfg.amm.n_update == 3
    assert cfg.postprocess.peak_ratio == 0.8 and cfg.schedule.sparse_every == 25
    cfg2 = cfg.with_overrides(["amm.capacity=30", "schedule.scan=forward"])
    assert cfg2.amm.capacity == 30 and cfg2.schedule.scan == "forward"
    with pytest.raises(InputError, match="unknown config key"):
        cfg.with_overrides(["amm.nope=1"])
    with pytest.raises(InputError):
        cfg.with_overrides(["amm.capacity=lots"])


@pytest.mark.parametrize("w,h", [(960, 540), (1080, 1920), (448, 448), (1441, 1079), (17, 5)])
def test_letterbox_round_trip_exact(w, h):
    lb = make_letterbox(w, h, 448)
    assert max(lb.new_w, lb.new_h) == 448
    rng = np.random.default_rng(0)
    boxes = rng.uniform(0, [w, h, w, h], size=(200, 4))
    back = boxes_letterbox_to_original(boxes_original_to_letterbox(boxes, lb), lb)
    np.testing.assert_allclose(back, boxes, rtol=0, atol=1e-9 * max(w, h))
    # the full frame maps onto the unpadded region
    full = boxes_original_to_letterbox(np.array([0, 0, w, h], float), lb)
    np.testing.assert_allclose(full, [lb.pad_x, lb.pad_y, lb.pad_x + lb.new_w, lb.pad_y + lb.new_h])
    img = np.full((h, w, 3), 200, np.uint8)
    out = letterbox_image(img, lb)
    assert out.shape == (448, 448, 3)
    assert out[lb.pad_y : lb.pad_y + lb.new_h, lb.pad_x : lb.pad_x + lb.new_w].min() == 200
    assert out.sum() == 200 * 3 * lb.new_w * lb.new_h


def test_cli_help_and_unknown_command(capsys):
    assert run_cli(["--help"]) == 0
    assert run_cli(["no-such-command"]) != 0
