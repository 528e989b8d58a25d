"""Clip-frame numbering: frame indices burnt into the pixels must come back as the annotation's
5 fps frame numbers, for 5 fps clips (index mapping) and higher-rate sources (timestamp mapping)."""

from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path

import av
import numpy as np
import pytest

from eagle_cli.cli.main import run_cli
from eagle_cli.geometry.letterbox import points_original_to_letterbox
from eagle_cli.preprocess.cache import ClipCache
from tests.pattern_video import (
    code_cell_centres,
    read_frame_code,
    vq2d_annotations_for_clips,
    write_pattern_video,
)

W, H = 192, 112  # 16:9-ish landscape; cell = 14 px


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("numbering")
    clips = d / "clips"
    clips.mkdir()
    write_pattern_video(clips / "c5.mp4", 30, 5.0, W, H)
    write_pattern_video(clips / "c30.mp4", 150, 30.0, W, H)
    write_pattern_video(clips / "c2997.mkv", 150, 30000 / 1001, W, H)
    write_pattern_video(clips / "portrait.mp4", 20, 5.0, H, W)
    code_box = (0, 0, 4 * 14, 3 * 14)  # the visual crop covers the code cells
    spec = {
        "c5": dict(width=W, height=H, query_frame=25, crop_frame=7, crop_box=code_box, track=(3, 9)),
        "c30": dict(width=W, height=H, query_frame=24, crop_frame=11, crop_box=code_box, track=(2, 5)),
        "c2997": dict(width=W, height=H, query_frame=24, crop_frame=13, crop_box=code_box, track=(2, 5)),
        "portrait": dict(width=H, height=W, query_frame=19, crop_frame=4, track=(1, 2)),
    }
    (d / "vq_val.json").write_text(json.dumps(vq2d_annotations_for_clips(spec)))
    rc = run_cli(["preprocess", "--annotations", str(d / "vq_val.json"), "--clips", str(clips),
                  "--out", str(d / "cache"), "--workers", "1", "--quiet"])
    assert rc == 0
    return d / "cache"


def codes(c: ClipCache) -> list[int]:
    w, h = c.original_size
    centres = points_original_to_letterbox(code_cell_centres(w, h), c.letterbox)
    return [read_frame_code(c.frame(i), centres) for i in range(c.num_frames)]


def test_5fps_clip_is_index_mapped(cache: Path) -> None:
    c = ClipCache.open(cache, "c5")
    assert c.meta["frame_mapping"]["method"] == "index"
    assert c.num_frames == 26  # frames 0..query_frame
    assert codes(c) == list(range(26))
    assert c.fps == 5.0 and c.original_size == (W, H)


def test_30fps_clip_is_timestamp_mapped(cache: Path) -> None:
    c = ClipCache.open(cache, "c30")
    assert c.meta["frame_mapping"]["method"] == "timestamp"
    assert c.num_frames == 25
    assert codes(c) == [6 * i for i in range(25)]  # t = i / 5 s is source frame 6 i
    assert c.meta["frame_mapping"]["source_indices"] == [6 * i for i in range(25)]


def test_2997fps_clip_takes_nearest_timestamp(cache: Path) -> None:
    c = ClipCache.open(cache, "c2997")
    period = Fraction(1001, 30000)
    expected = [min(range(150), key=lambda k: (abs(k * period - Fraction(i, 5)), k)) for i in range(25)]
    assert expected[:4] == [0, 6, 12, 18] and expected[24] == 144
    assert codes(c) == expected


def test_visual_crop_is_original_resolution_from_annotated_frame(cache: Path) -> None:
    for uid, fno, factor in [("c5", 7, 1), ("c30", 11, 6)]:
        c = ClipCache.open(cache, uid)
        crop, box = c.visual_crop(0, "1")
        np.testing.assert_array_equal(box, [0, 0, 56, 42])
        assert crop.shape == (42, 56, 3) and crop.dtype == np.uint8
        # the crop holds the code cells of source frame fno * factor, at original pixels
        assert read_frame_code(crop, code_cell_centres(W, H)) == fno * factor
        # and equals that frame decoded independently
        with av.open(str(cache.parent / "clips" / f"{uid}.mp4")) as cont:
            ref = next(f for k, f in enumerate(cont.decode(video=0)) if k == fno * factor)
            np.testing.assert_array_equal(crop, ref.to_ndarray(format="rgb24")[:42, :56])


def test_portrait_and_meta(cache: Path) -> None:
    c = ClipCache.open(cache, "portrait")
    assert c.original_size == (H, W)
    assert (c.letterbox.new_w, c.letterbox.new_h) == (round(448 * H / W), 448)
    assert codes(c) == list(range(20))
    f = c.frames([3, 0, 19])
    assert f.shape == (3, 448, 448, 3) and f.dtype == np.uint8
    assert np.all(f[:, :, : c.letterbox.pad_x - 16] <= 2)  # zero padding (JPEG ringing near the edge aside)
    m = c.meta
    assert m["format_version"] == 3 and m["source"]["hash"].startswith("xxh3-128:")
    assert m["source"]["size"] == (cache.parent / "clips" / "portrait.mp4").stat().st_size
    assert len(c.blur_scores) == len(c.blur_flags) == c.num_frames
