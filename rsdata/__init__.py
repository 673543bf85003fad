"""rsdata: the dataset toolkit of the Robot Semantics Dataset (RS-RGBD)."""

from __future__ import annotations

__version__ = "0.1.0"

from rsdata.errors import RsdataError  # noqa: E402

__all__ = ["ClipDataset", "Dataset", "RsdataError", "__version__", "ingest"]


def __getattr__(name: str):  # lazy: keep `import rsdata` cheap
    if name == "Dataset":
        from rsdata.dataset import Dataset

        return Dataset
    if name == "ClipDataset":  # needs torch: imported only when asked for
        from rsdata.clips.dataset import ClipDataset

        return ClipDataset
    if name == "ingest":
        from rsdata.ingest import ingest

        return ingest
    raise AttributeError(name)
