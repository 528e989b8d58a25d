"""Pictures people use: track strips without letterbox bars, zoomed, with the crop; the reason a query has
no detection; score labels from the run's config; VQ3D plots naming their queries; quiet third parties."""

from __future__ import annotations

import os

import cv2
import numpy as np

from eagle_cli.config import PostprocessConfig
from eagle_cli.geometry.letterbox import make_letterbox
from eagle_cli.utils import quiet
from eagle_cli.vq2d.plots import (
    TILE,
    no_detection_reason,
    plot_score_curve,
    presence_series,
    score_label,
    track_overlay,
)
from eagle_cli.vq3d.visualize import query_name


class FakeCache:
    """A 960x540 clip letterboxed to 448 (bars of 98 rows above and below): white image, black bars."""

    def __init__(self) -> None:
        self.letterbox = make_letterbox(960, 540, 448)
        self.num_frames = 30

    def frame(self, i: int) -> np.ndarray:
        lb = self.letterbox
        img = np.zeros((448, 448, 3), np.uint8)
        img[lb.pad_y:lb.pad_y + lb.new_h, lb.pad_x:lb.pad_x + lb.new_w] = 255
        return img

    def visual_crop(self, annotation_index, qset_id):
        return np.full((40, 30, 3), (255, 0, 0), np.uint8), np.array([0, 0, 30, 40.0])  # red, RGB


def record(bboxes, frames=(0, 1, 2), scores=(0.0, 0.0, 0.0), fallback=None, boxes=None):
    return {"clip_uid": "abcdef0123", "annotation_index": 0, "qset_id": "1", "query_frame": 25,
            "method": "eagle", "frames": list(frames), "scores": list(scores), "smoothed": list(scores),
            "boxes": boxes if boxes is not None else [[1, 1, 5, 5]] * len(frames),
            "response_track": {"bboxes": bboxes, "score": 0.0}, "postprocess": {"fallback": fallback}}


def test_track_strip_has_no_letterbox_bars_and_zooms(tmp_path):
    pred = [{"fno": f, "x1": 100, "y1": 300, "x2": 120, "y2": 320} for f in (10, 11, 12)]
    gt = {f: np.array([600.0, 100.0, 620.0, 120.0]) for f in (20, 21)}
    out = tmp_path / "strip.png"
    track_overlay(record(pred), gt, FakeCache(), out)
    img = cv2.imread(str(out))
    legend = img.shape[0] - TILE
    assert legend > 0 and img.shape[1] == TILE * 6  # the crop + 5 frames (3 predicted, 2 GT)
    tiles = img[legend:, TILE:]
    assert (tiles.max(axis=2) < 20).mean() < 0.05  # a few label pixels, no bars
    # a 20 px box (about 9 px in the letterbox) is drawn large: its red outline spans tens of pixels
    red = (tiles[:, :TILE, 2] > 200) & (tiles[:, :TILE, 0] < 80) & (tiles[:, :TILE, 1] < 80)
    ys, xs = np.nonzero(red)
    assert xs.max() - xs.min() > 30
    crop_tile = img[legend:, :TILE]
    assert ((crop_tile[:, :, 2] > 200) & (crop_tile[:, :, 0] < 50)).sum() > 500  # the visual crop is shown


def test_no_detection_reason_and_plot(tmp_path):
    assert no_detection_reason(record([{"fno": 1, "x1": 0, "y1": 0, "x2": 1, "y2": 1}])) is None
    assert "no frame before the query frame" in no_detection_reason(record([], frames=(), scores=(),
                                                                          fallback="no_frames"))
    assert "no frame produced a box" in no_detection_reason(record([], fallback="no_signal",
                                                                   boxes=[None, None, None]))
    assert "every per-frame score is 0" in no_detection_reason(record([], fallback="no_signal"))
    assert "around the chosen peak" in no_detection_reason(record([], scores=(0.2, 0.5, 0.1)))
    out = tmp_path / "scores.png"
    plot_score_curve(record([], fallback="no_signal"), (5, 8), 0.8, 0.7, out, label="sqrt(s_conf x v)")
    assert out.stat().st_size > 1000


def test_score_label_follows_the_run_config():
    assert score_label({"fusion": {"score": "geometric"}}, "eagle") == "sqrt(s_conf x v)"
    assert score_label({"fusion": {"score": "s_conf"}}, "eagle") == "s_conf"
    assert score_label(None, "template") == "template match"


def test_vq3d_plot_names_queries():
    assert query_name({"annotation_index": 2, "query_set": "3"}) == "ann 2 q3"


def test_third_party_logging_off_unless_verbose(monkeypatch):
    import pycolmap

    monkeypatch.delenv("GLOG_minloglevel", raising=False)
    quiet.set_verbose(False)
    assert os.environ.get("GLOG_minloglevel") == "2" and not quiet.is_verbose()  # noqa: SIM112 - glog spells it so
    pycolmap.logging.minloglevel = 0
    quiet.quiet_pycolmap(pycolmap)
    assert pycolmap.logging.minloglevel == 2
    quiet.set_verbose(True)
    pycolmap.logging.minloglevel = 0
    quiet.quiet_pycolmap(pycolmap)
    assert pycolmap.logging.minloglevel == 0
    quiet.set_verbose(False)


def test_verbose_anywhere_on_the_line(capsys, monkeypatch):
    from eagle_cli.cli.main import run_cli

    monkeypatch.setenv(quiet.VERBOSE_ENV, "0")
    assert run_cli(["config", "show", "--verbose"]) == 0 and quiet.is_verbose()
    assert "method: eagle" in capsys.readouterr().out
    assert run_cli(["config", "show"]) == 0 and not quiet.is_verbose()


def test_presence_series_is_what_the_presence_rule_reads(tmp_path):
    """A two-level presence curve, median window 1: the split puts the levels at u = -1/2 and +1/2, so
    P = sigmoid(-/+ slope / 2 + offset); frames from the query frame on have no P."""
    post = PostprocessConfig(rule="presence", median_window=1)
    curve = [0.2, 0.2, 0.8, 0.8, 0.2, 0.9]
    rec = {**record([], frames=range(6), scores=[0.5] * 6), "presence": curve, "query_frame": 5}
    got = presence_series(rec, post, None)
    lo = 1 / (1 + np.exp(post.presence_slope / 2 - post.presence_offset))
    hi = 1 / (1 + np.exp(-post.presence_slope / 2 - post.presence_offset))
    assert np.allclose(got["p"][:5], [lo, lo, hi, hi, lo]) and np.isnan(got["p"][5])
    assert got["curve"].tolist() == curve and got["smoothed"][:5].tolist() == curve[:5]
    assert (got["threshold"], got["extend"]) == (post.presence_threshold, post.presence_extend)
    assert presence_series(rec, PostprocessConfig(), None) is None  # the relative rule: the score curve
    assert presence_series(record([]), post, None) is None  # no presence curve in the record
    out = tmp_path / "presence.png"
    plot_score_curve(rec, (2, 3), 0.8, 0.7, out, presence=got)
    assert cv2.imread(str(out)) is not None
