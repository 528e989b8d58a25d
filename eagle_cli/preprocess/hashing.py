"""Content hashes of the frame cache: the source video, frames.bin, the crops and meta.json.

They identify content (a cache made from other inputs is never reused, a damaged file is named), they
do not guard against an adversary, so a fast non-cryptographic 128-bit hash serves: xxh3-128 hashes a
frame's JPEG at about 25 GB/s on one core here, against 0.8 GB/s for blake2b, whose cost was a visible
part of a 540p frame.
"""

from __future__ import annotations

from pathlib import Path

import xxhash

HASH_NAME = "xxh3-128"


def new_hasher() -> xxhash.xxh3_128:
    """An incremental hasher: `.update(bytes)`, then `hash_string_of(h)`."""
    return xxhash.xxh3_128()


def hash_string_of(hasher: xxhash.xxh3_128) -> str:
    """'xxh3-128:<32 hex digits>' of what the hasher has seen."""
    return f"{HASH_NAME}:{hasher.hexdigest()}"


def bytes_hash(data: bytes | memoryview) -> str:
    """'xxh3-128:<32 hex digits>' of a byte string."""
    return f"{HASH_NAME}:{xxhash.xxh3_128_hexdigest(data)}"


def file_hash(path: str | Path, chunk: int = 1 << 20) -> str:
    """'xxh3-128:<32 hex digits>' of a whole file, read in `chunk`-byte blocks."""
    h = new_hasher()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return hash_string_of(h)
