"""``rsdata demo``."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    """Add the command to ``app``."""
    app.command(
        "demo",
        help=(
            "Generate a small realistic sample (RealSense .bag and .db3, video, WAM log, RS-RGBD frame folder), "
            "ingest it and show info.\n\nExample: rsdata demo --out /tmp/rsdata-demo"
        ),
    )(demo_command)


def demo_command(
    out: Path = typer.Option(Path("rsdata-demo"), "--out", "-o", help="Work folder for the sample and the dataset."),
    workers: int = typer.Option(2, "--workers", "-j", min=1, help="Parallel workers."),
) -> None:
    from rich.console import Console

    from rsdata.cli.info import info_command
    from rsdata.demo import run_demo

    console = Console()
    console.print(f"[bold]rsdata demo[/]: writing the sample to {out / 'sample'} and ingesting it into {out / 'dataset'}")
    report, note, _info = run_demo(out, workers)
    for r in report.results:
        console.print(f"  {r.status:9s} {r.episode or r.source}  {r.message}", highlight=False)
    if note:
        console.print(f"  {note}", highlight=False)
    info_command(out / "dataset", as_json=False)
    console.print(f"\nOpen any {out}/dataset/episodes/*/streams.mcap in Foxglove Studio to see the streams.")
    if report.failed:
        raise typer.Exit(1)
