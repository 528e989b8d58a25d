"""The `eagle` command. Sub-commands live in sibling modules, each with `register(app)`;
they only parse arguments and call the library. The typer app is built on first use, so that
`eagle evaluate vq2d` (fast_evaluate) starts without importing typer."""

from __future__ import annotations

import os
import sys
from typing import Any

_APP: Any = None


def _build_app() -> Any:
    import typer

    from eagle_cli import __version__
    from eagle_cli.cli import (
        compare,
        config_cmd,
        evaluate,
        geometry,
        merge,
        plot,
        predict,
        preprocess,
        report,
        train,
    )
    from eagle_cli.cli import synth as synth_cmd
    from eagle_cli.utils.quiet import set_verbose

    app = typer.Typer(
        name="eagle",
        help="EAGLE visual query localization and Ego4D VQ2D/VQ3D batch toolkit.",
        no_args_is_help=True,
        pretty_exceptions_enable=False,
        add_completion=False,
    )

    def show_version(value: bool) -> None:
        if value:
            typer.echo(f"eagle {__version__}")
            raise typer.Exit()

    @app.callback()
    def _options(
        version: bool = typer.Option(False, "--version", callback=show_version, is_eager=True,
                                     help="print the version and exit"),
        verbose: bool = typer.Option(False, "--verbose", help="let third-party libraries log (pycolmap, "
                                     "torch warnings); the same as --verbose after a command"),
    ) -> None:
        """EAGLE visual query localization and Ego4D VQ2D/VQ3D batch toolkit."""
        if verbose:
            set_verbose(True)

    for mod in (evaluate, compare, report, synth_cmd, preprocess, predict, merge, train, geometry, plot,
                config_cmd):
        mod.register(app)
    return app


def __getattr__(name: str) -> Any:  # `from eagle_cli.cli.main import app` still works
    global _APP
    if name == "app":
        if _APP is None:
            _APP = _build_app()
        return _APP
    raise AttributeError(name)


def _run_typer(argv: list[str] | None) -> int:
    import typer

    try:  # typer >= 0.29 vendors click
        from typer._click.exceptions import ClickException, NoArgsIsHelpError
    except ImportError:  # pragma: no cover - older typer uses click itself
        from click.exceptions import ClickException

        NoArgsIsHelpError = ()  # type: ignore[assignment]
    try:
        rv = __getattr__("app")(args=argv, prog_name="eagle", standalone_mode=False)
    except NoArgsIsHelpError as exc:  # type: ignore[misc]
        exc.show()
        return 0
    except typer.Abort:
        print("aborted", file=sys.stderr)
        return 130
    except ClickException as exc:  # usage errors: the same `error:` line as every other bad input
        ctx = getattr(exc, "ctx", None)
        hint = f"\n  (see `{ctx.command_path} --help`)" if ctx is not None else ""
        print(f"error: {exc.format_message()}{hint}", file=sys.stderr)
        return exc.exit_code
    return rv if isinstance(rv, int) else 0


def run_cli(argv: list[str] | None = None) -> int:
    """Run the CLI and return its exit code; user errors are printed, never raised."""
    from eagle_cli.cli.fast_evaluate import try_run

    args = list(sys.argv[1:] if argv is None else argv)
    verbose = "--verbose" in args
    if verbose and args and args[0] != "--verbose":  # `eagle CMD ... --verbose`: one flag for every command
        args = ["--verbose", *[a for a in args if a != "--verbose"]]
    try:
        # `evaluate vq2d` loads no library that logs (and never takes --verbose): it skips set_verbose and
        # the logging module that it imports (a few ms of the scorer's start-up)
        if try_run(args):
            return 0
        from eagle_cli.utils.quiet import set_verbose

        set_verbose(verbose)
        return _run_typer(args)
    except Exception as exc:
        # eagle_cli.errors (dataclasses) is loaded by whatever raised one; `evaluate vq2d` starts without it
        from eagle_cli.errors import EagleError

        if not isinstance(exc, EagleError):
            raise
        from eagle_cli.inputs import Interrupted  # imported already when raised; kept off the fast path

        if isinstance(exc, Interrupted):  # not an error of the user's: say what was kept and how to resume
            print(exc.render(), file=sys.stderr)
            return exc.exit_code
        print(f"error: {exc.render()}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def main() -> None:
    from eagle_cli.cli import fast_evaluate

    rc = run_cli()
    if fast_evaluate.RAN:
        # `evaluate vq2d` is done and its files are written: end the process without freeing the parsed
        # files object by object (a tenth of the scorer's CPU time). Nothing else runs at exit on this path.
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except OSError:  # stdout closed early (| head): the exit code still tells
            pass
        os._exit(rc)
    sys.exit(rc)


if __name__ == "__main__":
    main()
