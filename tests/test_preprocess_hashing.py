"""The frame cache's content hashes: the algorithm is xxh3-128, one-shot equals incremental, and a
file hash is independent of the read block size."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from eagle_cli.preprocess.hashing import bytes_hash, file_hash, hash_string_of, new_hasher


def test_known_vector_of_the_empty_input() -> None:
    # XXH3_128 of zero bytes, seed 0, from the xxHash reference sanity checks
    # (high 64 bits 0x99AA06D3014798D8, low 64 bits 0x6001C324468D497F)
    assert bytes_hash(b"") == "xxh3-128:99aa06d3014798d86001c324468d497f"


def test_incremental_equals_one_shot_and_bytes_differ() -> None:
    data = os.urandom(100_003)
    h = new_hasher()
    for a in range(0, len(data), 4096):
        h.update(data[a : a + 4096])
    assert hash_string_of(h) == bytes_hash(data) == bytes_hash(memoryview(data))
    flipped = bytes([data[0] ^ 1]) + data[1:]
    assert bytes_hash(flipped) != bytes_hash(data)


@pytest.mark.parametrize("chunk", [1, 7, 4096, 1 << 20])
def test_file_hash_does_not_depend_on_the_block_size(tmp_path: Path, chunk: int) -> None:
    data = os.urandom(10_000)
    p = tmp_path / "f.bin"
    p.write_bytes(data)
    assert file_hash(p, chunk=chunk) == bytes_hash(data)


def test_a_cache_of_the_previous_format_is_named_as_older_not_damaged(tmp_path: Path) -> None:
    import json

    from eagle_cli.errors import InputError
    from eagle_cli.preprocess.cache import FORMAT_NAME, FORMAT_VERSION, ClipCache

    clip = tmp_path / "c1"
    clip.mkdir()
    meta = {"format": FORMAT_NAME, "format_version": FORMAT_VERSION - 1, "clip_uid": "c1"}
    (clip / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match=r"c1/meta.json.*older eagle-vq \(format_version 2; this version "
                                         r"reads 3\); rerun `eagle preprocess`"):
        ClipCache.open(tmp_path, "c1")
