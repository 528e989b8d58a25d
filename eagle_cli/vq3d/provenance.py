"""Where a VQ3D run's per-frame geometry comes from, for its "weights: ..." line."""

from __future__ import annotations


def geometry_source(geometry: str, vggt_weights: object = None) -> str:
    """Where VQ3D's per-frame geometry comes from."""
    if geometry == "given":
        return "geometry given (poses, intrinsics and depth from the sidecars, no weights)"
    if geometry == "colmap":
        return "geometry colmap (structure from motion, weight-free)"
    return f"geometry vggt from {vggt_weights}"


def geometry_line(geometry: str, vggt_weights: object = None) -> str:
    return f"weights: {geometry_source(geometry, vggt_weights)}"
