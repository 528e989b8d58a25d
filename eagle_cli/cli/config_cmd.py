"""`eagle config show`: the effective config as YAML (thin: build the config, print it)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

config_app = typer.Typer(help="The pipeline config: print the effective values.", no_args_is_help=True)


def register(app: typer.Typer) -> None:
    app.add_typer(config_app, name="config")


@config_app.command("show")
def show_cmd(
    config: Annotated[
        Path | None,
        typer.Option("--config", help="YAML/TOML config, a file `show` printed, or a run's "
                     "PRED.json.config.json"),
    ] = None,
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="config override, e.g. amm.enabled=false")
    ] = None,
    schema: Annotated[
        bool, typer.Option("--schema", help="print the JSON Schema instead: every key's type, default, "
                           "range (minimum, maximum, minItems) and meaning")
    ] = False,
) -> None:
    """Print the config a run with these --config / --set options would use, as YAML (what --config reads)."""
    from eagle_cli import inputs
    from eagle_cli.config import EagleConfig

    inputs.raise_problems(inputs.check_input_file("--config", config))
    if schema:
        import json

        typer.echo(json.dumps(EagleConfig.model_json_schema(), indent=2))
        return
    cfg = (EagleConfig.from_file(config) if config else EagleConfig()).with_overrides(list(set_ or []))
    typer.echo(cfg.to_yaml(), nl=False)
