"""The ``rsdata`` command: a thin Typer layer over the Python API.

Errors of the project's hierarchy become one line on stderr and exit code 1
(``rsdata.cli.common``); ``--debug`` shows the traceback instead. Command modules
import their heavy libraries inside the command, so ``--help`` stays fast.
"""

from __future__ import annotations

import os

import typer

from rsdata import __version__
from rsdata.cli import (
    annotate,
    attach,
    attention,
    clips,
    demo,
    evaluate,
    experiment,
    export,
    features,
    graph,
    info,
    ingest,
    label,
    splits,
    stream,
    train,
    validate,
    vocab,
)
from rsdata.cli.common import RsdataGroup, set_debug

app = typer.Typer(
    name="rsdata",
    cls=RsdataGroup,
    help=(
        "Dataset toolkit for the Robot Semantics Dataset (RS-RGBD): ingest RealSense bags, videos, WAM joint logs "
        "and RS-RGBD/LeRobot datasets into MCAP + Parquet; inspect (info, clips); label (annotate, label) and "
        "validate against the OWL ontology; leak-checked splits; train, predict, evaluate and stream the thesis's "
        "video-to-command models with their attention; knowledge graphs; export to LeRobot.\n\n"
        "Errors are one line, `error: <file or thing>: <what> — <hint>`: exit 1 for bad input, 2 for bad usage "
        "(validate: 1 findings, 2 unusable input), 130 for an interrupt; --debug shows the traceback."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"rsdata {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    debug: bool = typer.Option(False, "--debug", help="Show full tracebacks for errors."),
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
) -> None:
    set_debug(debug)


for _command in (ingest, info, attach, annotate, validate, vocab, splits, clips, features, train, attention, stream,
                 evaluate, graph, demo, label, experiment, export):
    _command.register(app)


ARROW_POOL_VARIABLE = "ARROW_DEFAULT_MEMORY_POOL"


def main() -> None:
    """Entry point (``rsdata``).

    Arrow's allocator is the system's unless the user chose one: pyarrow's
    default, mimalloc, keeps pages that Parquet reads freed, so a command's
    peak memory grew with the episode's length (docs/benchmarks.md, Scale).
    Set before pyarrow is imported (the commands import it lazily), and
    inherited by ingest's worker processes.
    """
    os.environ.setdefault(ARROW_POOL_VARIABLE, "system")
    app()
