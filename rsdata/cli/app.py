"""The ``rsdata`` command: a thin Typer layer over the Python API.

Errors of the project's hierarchy become one line on stderr and exit code 1;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import sys

import typer
from rich.console import Console
from rich.markup import escape

from rsdata import __version__
from rsdata.errors import RsdataError

app = typer.Typer(
    name="rsdata",
    help="Dataset toolkit for the Robot Semantics Dataset (RS-RGBD): ingest, inspect, validate.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
err = Console(stderr=True)
state = {"debug": False}


def _version(value: bool) -> None:
    if value:
        typer.echo(f"rsdata {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    debug: bool = typer.Option(False, "--debug", help="Show full tracebacks for errors."),
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
) -> None:
    state["debug"] = debug


def fail(message: str, code: int = 1) -> None:
    """Print one error line and exit."""
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def _register() -> None:
    from rsdata.cli import (
        annotate,
        attach,
        attention,
        clips,
        demo,
        evaluate,
        features,
        graph,
        info,
        ingest,
        splits,
        stream,
        train,
        validate,
        vocab,
    )

    for command in (ingest, info, attach, annotate, validate, vocab, splits, clips, features, train, attention, stream,
                    evaluate, graph, demo):
        command.register(app)


_register()


def main() -> None:
    """Entry point: run the app, turning rsdata errors into one-line messages."""
    debug = "--debug" in sys.argv[1:]
    try:
        app()  # standalone: usage errors print click's message and exit 2
    except (RsdataError, OSError) as exc:
        if debug:
            raise
        err.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False, soft_wrap=True)
        sys.exit(1)
    except KeyboardInterrupt:
        err.print("interrupted: committed episodes are intact; re-run to finish", highlight=False)
        sys.exit(130)
