"""Source kinds and how to recognise them.

A converter is a module exposing ``KIND`` (a short name), ``detect(path) -> bool``
(cheap: extension and magic bytes, never a full read) and
``open_recording(path, profile=None) -> Recording``. A new source kind is one
module plus one line in :data:`CONVERTERS`.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType

from rsdata.errors import UnknownSourceError
from rsdata.format.records import Recording

# Order matters: the first converter whose ``detect`` accepts the path wins.
CONVERTERS: tuple[str, ...] = (
    "rsdata.converters.realsense_ros1",
    "rsdata.converters.realsense_ros2",
    "rsdata.converters.frame_folder",
    "rsdata.converters.video",
    "rsdata.converters.wam_log",
)


def _modules() -> list[ModuleType]:
    return [importlib.import_module(name) for name in CONVERTERS]


def _detects(module: ModuleType, path: Path) -> bool:
    """A converter's ``detect`` that can never raise (a damaged file is simply not claimed)."""
    try:
        return bool(module.detect(path))
    except Exception:  # noqa: BLE001 - detection must not abort a folder scan
        return False


def kinds() -> list[str]:
    """Names of every known source kind."""
    return [m.KIND for m in _modules()]


def converter_for(path: Path, kind: str | None = None) -> ModuleType:
    """Return the converter module for ``path`` (or the one named ``kind``)."""
    for module in _modules():
        if kind is not None:
            if module.KIND == kind:
                return module
        elif _detects(module, path):
            return module
    if kind is not None:
        raise UnknownSourceError(f"unknown source kind {kind!r} (known: {', '.join(kinds())})", path)
    raise UnknownSourceError(
        f"no converter recognises this source (known kinds: {', '.join(kinds())})", path
    )


def open_recording(path: Path, kind: str | None = None, profile: str | None = None) -> Recording:
    """Detect the source kind of ``path`` and open it as a :class:`Recording`."""
    return converter_for(path, kind).open_recording(path, profile=profile)
