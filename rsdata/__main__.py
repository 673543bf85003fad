"""``python -m rsdata`` runs the CLI."""

from rsdata.cli.app import main

main()
