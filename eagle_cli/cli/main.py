"""The `eagle` command. Sub-commands live in sibling modules, each with `register(app)`;
they only parse arguments and call the library."""

from __future__ import annotations

import sys

import typer

from eagle_cli.errors import EagleError

try:  # typer >= 0.29 vendors click
    from typer._click.exceptions import ClickException, NoArgsIsHelpError
except ImportError:  # pragma: no cover - older typer uses click itself
    from click.exceptions import ClickException

    NoArgsIsHelpError = ()  # type: ignore[assignment]
Abort = typer.Abort

app = typer.Typer(
    name="eagle",
    help="EAGLE visual query localization and Ego4D VQ2D/VQ3D batch toolkit.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)


def _register_all() -> None:
    from eagle_cli.cli import compare, evaluate, plot, predict, preprocess, report, synth

    for mod in (evaluate, compare, report, synth, preprocess, predict, plot):
        mod.register(app)


_register_all()


def run_cli(argv: list[str] | None = None) -> int:
    """Run the CLI and return its exit code; user errors are printed, never raised."""
    try:
        rv = app(args=argv, prog_name="eagle", standalone_mode=False)
    except EagleError as exc:
        print(f"error: {exc.render()}", file=sys.stderr)
        return exc.exit_code
    except NoArgsIsHelpError as exc:  # type: ignore[misc]
        exc.show()
        return 0
    except Abort:
        print("aborted", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except ClickException as exc:
        exc.show()
        return exc.exit_code
    return rv if isinstance(rv, int) else 0


def main() -> None:
    sys.exit(run_cli())


if __name__ == "__main__":
    main()
