"""Locate the data folders (profiles, ontology, rules) shipped with rsdata.

In a wheel they live under ``rsdata/_data/<name>``; in a source checkout they are
the top-level folders of the same name.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def data_dir(name: str) -> Path:
    """Return the folder of shipped data called ``name`` (e.g. ``converters``)."""
    for candidate in (_PACKAGE / "_data" / name, _PACKAGE.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"rsdata data folder {name!r} is missing from the installation")
