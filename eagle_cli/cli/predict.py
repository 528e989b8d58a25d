"""`eagle predict` group: vq2d (cli/predict_vq2d.py), vq3d and all (cli/predict_vq3d.py)."""

from __future__ import annotations

import typer

predict_app = typer.Typer(help="Run EAGLE: 2D response tracks (vq2d), 3D positions (vq3d), or both (all).",
                          no_args_is_help=True)


def register(app: typer.Typer) -> None:
    from eagle_cli.cli import predict_vq2d, predict_vq3d

    predict_vq2d.register(predict_app)
    predict_vq3d.register(predict_app)
    app.add_typer(predict_app, name="predict")
