"""`eagle geometry ego4d`: `given` geometry sidecars from Ego4D's released VQ3D camera poses (thin)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

geometry_app = typer.Typer(help="Per-clip geometry sidecars (<clip_uid>.npz) for `eagle predict vq3d`.",
                           no_args_is_help=True)


def register(app: typer.Typer) -> None:
    app.add_typer(geometry_app, name="geometry")


@geometry_app.command("ego4d")
def ego4d_cmd(
    out: Annotated[Path, typer.Option("--out", help="folder for <clip_uid>.npz sidecars")],
    poses_json: Annotated[
        Path | None, typer.Option("--poses-json", help="Ego4D all_clips_camera_poses.json")
    ] = None,
    poses_root: Annotated[
        Path | None,
        typer.Option("--poses-root", help="folder of <clip_uid>/egovideo/superglue_track/poses/*.npy "
                     "(Ego4D clips_camera_poses_5fps)"),
    ] = None,
    intrinsics: Annotated[
        Path | None,
        typer.Option("--intrinsics", help="3x3 intrinsics.txt for every clip (default: "
                     "<clip_uid>/egovideo/intrinsics.txt under --poses-root)"),
    ] = None,
    annotations: Annotated[
        Path | None, typer.Option("--annotations", help="vq3d_<split>.json: only the clips it names")
    ] = None,
    depth_dir: Annotated[
        Path | None,
        typer.Option("--depth-dir", help="<clip_uid>.npy (N, H, W) metric depth in metres, for "
                     "--geometry given (Ego4D has none)"),
    ] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="replace existing sidecars")] = False,
) -> None:
    """Write OUT/<clip_uid>.npz (K, c2w, valid; depth with --depth-dir) from the released poses.

    Without depth the sidecars are the alignment reference of `eagle predict vq3d --geometry colmap|vggt
    --poses-dir OUT`; with --depth-dir they serve `--geometry given --geometry-dir OUT`."""
    from eagle_cli import inputs
    from eagle_cli.errors import Problem
    from eagle_cli.utils.io import read_json
    from eagle_cli.vq3d.ego4d_poses import plan_ego4d_sidecars, write_planned_sidecars

    problems = (
        inputs.check_input_file("--poses-json", poses_json)
        + (inputs.check_input_folder("--poses-root", poses_root) if poses_root is not None else [])
        + inputs.check_input_file("--intrinsics", intrinsics)
        + inputs.check_input_file("--annotations", annotations)
        + (inputs.check_input_folder("--depth-dir", depth_dir) if depth_dir is not None else [])
        # --out: a folder that can be written and is none of the inputs; the sidecars in it are kept or
        # replaced one by one (--overwrite), below
        + inputs.check_outputs_vs_inputs(
            {"--out": out},
            {"--poses-json": poses_json, "--poses-root": poses_root, "--intrinsics": intrinsics,
             "--annotations": annotations, "--depth-dir": depth_dir},
            overwrite=None, kind="folder")
    )
    if (poses_json is None) == (poses_root is None):
        problems.append(Problem(inputs.OPTIONS, "--poses-json / --poses-root", "exactly one of them",
                                       "both" if poses_json else "neither"))
    if poses_json is not None and intrinsics is None:
        problems.append(Problem(inputs.OPTIONS, "--intrinsics", "a 3x3 intrinsics file (the pose JSON "
                                       "has no intrinsics)", "none"))
    inputs.raise_problems(problems)
    clip_uids = None
    if annotations is not None:
        clip_uids = vq3d_clip_uids(read_json(annotations), str(annotations))
    # one checking pass over every input (poses, intrinsics, depth, clip uids, targets), then the writes
    plan = plan_ego4d_sidecars(out, poses_json=poses_json, poses_root=poses_root, intrinsics=intrinsics,
                               clip_uids=clip_uids, depth_dir=depth_dir, overwrite=overwrite,
                               inputs=[p for p in (poses_json, intrinsics, annotations) if p is not None])
    s = write_planned_sidecars(plan)
    for uid in s.missing:
        typer.echo(f"warning: clip {uid} has no poses in the release (no sidecar)", err=True)
    kept = f", {len(s.skipped)} kept (exist; --overwrite replaces them)" if s.skipped else ""
    typer.echo(f"wrote {len(s.written)} sidecar(s) to {out}{kept}, {len(s.missing)} clip(s) without poses")


def vq3d_clip_uids(data: object, source: str) -> list[str]:
    """The clip_uids of a VQ3D annotation file, in file order; each must be a plain name (it names the
    sidecar file OUT/<clip_uid>.npz)."""
    import data_schemas
    from eagle_cli import inputs
    from eagle_cli.utils.names import plain_name_problems

    data_schemas.check(data, "vq3d_annotations", source)
    uids, problems = [], []
    for vi, v in enumerate(data["videos"]):  # type: ignore[index]
        for ci, c in enumerate(v["clips"]):
            if c["clip_uid"] is None:  # a clip without a uid has no poses in the release
                continue
            problems += plain_name_problems(source, f"videos[{vi}].clips[{ci}].clip_uid", c["clip_uid"])
            uids.append(c["clip_uid"])
    inputs.raise_problems(problems, f"{source}: clip uids that cannot name a sidecar file")
    return uids
