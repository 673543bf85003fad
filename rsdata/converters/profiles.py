"""Declarative per-device settings, kept as TOML files in the ``converters/`` folder.

A profile is selected by name (``realsense``, ``wam7_json``, ``barrett_logger_wam4``…)
or given as a path to a TOML file. Profiles hold topic-to-stream maps, column
layouts and nominal rates, so a new camera or robot needs a profile, not code.
"""

from __future__ import annotations

import tomllib
from functools import cache
from pathlib import Path
from typing import Any

from rsdata.errors import ProfileError
from rsdata.resources import data_dir


def available() -> list[str]:
    """Names of the profiles shipped with rsdata."""
    return sorted(p.stem for p in data_dir("converters").glob("*.toml"))


@cache
def _load_file(path: Path) -> dict[str, Any]:
    try:
        with path.open("rb") as handle:
            return tomllib.load(handle)
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(f"invalid TOML: {exc}", path) from None
    except OSError as exc:
        raise ProfileError(f"cannot read profile: {exc.strerror}", path) from None


def load(name_or_path: str, section: str | None = None) -> dict[str, Any]:
    """Load a profile by shipped name or file path; optionally check its ``kind``."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" and candidate.exists():
        path = candidate
    else:
        path = data_dir("converters") / f"{name_or_path}.toml"
        if not path.exists():
            raise ProfileError(
                f"unknown profile {name_or_path!r} (shipped: {', '.join(available())})", candidate
            )
    profile = _load_file(path)
    if section is not None and profile.get("kind") != section:
        raise ProfileError(f"profile is for {profile.get('kind')!r}, expected {section!r}", path)
    return profile
