"""Read caption predictions files: JSON Lines, CSV, and the 4-line text blocks of the original code.

JSON Lines and CSV rows carry ``id``, ``reference`` and ``prediction`` (and optionally ``split``).
A clip may have several references: repeat the row with the same id, or give ``reference`` as a
JSON list. Extra fields are ignored.

The text format is what cjiang2/robot_semantics ``experiments/experiment_RS-RGBD/evaluate.py`` and
cjiang2/video2command ``evaluate_iit-v2c.py`` write, one block per clip::

    ------------------------------------------
    <clip id>
    <prediction>
    <reference>

Those writers put the prediction first (``# Prediction`` / ``# Ground truth`` comments), but their
``cocoeval.py`` reads line 3 of a block as the ground truth, so the published scores swapped the two.
nqanh/video2command ``main/predict.py`` (the Keras IIT-V2C code) writes the reference first. Hence
``txt_order``: ``prediction-first`` (default, robot_semantics) or ``reference-first`` (nqanh).
Blocks separated by blank lines instead of dash lines are read too (then a prediction cannot be empty).
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rsdata.errors import SourceError

FORMATS = ("jsonl", "csv", "txt")
TXT_ORDERS = ("prediction-first", "reference-first")
_SUFFIXES = {".jsonl": "jsonl", ".ndjson": "jsonl", ".csv": "csv", ".txt": "txt"}


@dataclass
class Predictions:
    """One predictions file: a prediction and one or more references per clip id, in file order."""

    path: Path
    predictions: dict[str, str] = field(default_factory=dict)
    references: dict[str, list[str]] = field(default_factory=dict)
    splits: dict[str, str] = field(default_factory=dict)  # only clips whose rows name a split

    def __len__(self) -> int:
        return len(self.predictions)

    def subset(self, ids: list[str]) -> Predictions:
        """The same file restricted to ``ids`` (e.g. one split)."""
        return Predictions(
            self.path,
            {i: self.predictions[i] for i in ids},
            {i: self.references[i] for i in ids},
            {i: self.splits[i] for i in ids if i in self.splits},
        )


class _Collector:
    """Builds a :class:`Predictions`, checking each row and locating every problem."""

    def __init__(self, path: Path) -> None:
        self.out = Predictions(path)
        self.first_line: dict[str, int] = {}

    def fail(self, message: str, line: int) -> SourceError:
        return SourceError(message, self.out.path, where=f"line {line}")

    def add(self, clip: Any, prediction: Any, reference: Any, split: Any, line: int) -> None:
        if isinstance(clip, int) and not isinstance(clip, bool):
            clip = str(clip)
        if not isinstance(clip, str) or not clip.strip():
            raise self.fail(f"`id` must be a non-empty string, got {clip!r}", line)
        clip = clip.strip()
        refs = self._references(reference, line)
        out = self.out
        if clip not in out.predictions:
            if not isinstance(prediction, str):
                raise self.fail(f"clip {clip}: `prediction` must be a string, got {prediction!r}", line)
            out.predictions[clip], out.references[clip] = prediction, refs
            self.first_line[clip] = line
        else:
            if prediction is not None and prediction != out.predictions[clip]:
                raise self.fail(
                    f"clip {clip}: prediction {prediction!r} differs from "
                    f"{out.predictions[clip]!r} on line {self.first_line[clip]}",
                    line,
                )
            out.references[clip].extend(refs)
        if split is not None and split != "":
            if not isinstance(split, str):
                raise self.fail(f"clip {clip}: `split` must be a string, got {split!r}", line)
            if out.splits.setdefault(clip, split) != split:
                raise self.fail(
                    f"clip {clip}: split {split!r} differs from {out.splits[clip]!r} "
                    f"on line {self.first_line[clip]}",
                    line,
                )

    def _references(self, reference: Any, line: int) -> list[str]:
        refs = reference if isinstance(reference, list) else [reference]
        if not refs or not all(isinstance(r, str) and r.strip() for r in refs):
            raise self.fail(
                f"`reference` must be a non-empty string or a non-empty list of them, got {reference!r}", line
            )
        return list(refs)

    def done(self) -> Predictions:
        if not self.out.predictions:
            raise SourceError("no predictions in the file", self.out.path)
        return self.out


def detect_format(path: Path) -> str:
    """``jsonl``, ``csv`` or ``txt`` from the file name's suffix."""
    fmt = _SUFFIXES.get(path.suffix.lower())
    if fmt is None:
        raise SourceError(
            f"cannot tell the predictions format from the suffix `{path.suffix}` "
            f"(use .jsonl, .csv or .txt, or name the format)",
            path,
        )
    return fmt


def read_predictions(
    path: str | Path, fmt: str | None = None, txt_order: str = "prediction-first"
) -> Predictions:
    """Read a predictions file (format from the suffix unless ``fmt`` names it)."""
    path = Path(path)
    fmt = fmt or detect_format(path)
    if fmt not in FORMATS:
        raise SourceError(f"unknown predictions format {fmt!r} (choose from {', '.join(FORMATS)})", path)
    if txt_order not in TXT_ORDERS:
        raise SourceError(
            f"unknown text block order {txt_order!r} (choose from {', '.join(TXT_ORDERS)})", path
        )
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise SourceError("no such predictions file", path) from None
    except UnicodeDecodeError as exc:
        raise SourceError(f"not UTF-8 text ({exc.reason} at byte {exc.start})", path) from None
    collector = _Collector(path)
    {"jsonl": _read_jsonl, "csv": _read_csv, "txt": _read_txt}[fmt](text, collector, txt_order)
    return collector.done()


def _read_jsonl(text: str, c: _Collector, _order: str) -> None:
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            raise c.fail(f"not JSON: {exc.msg} (column {exc.colno})", n) from None
        if not isinstance(row, dict):
            raise c.fail(f"expected a JSON object, got {type(row).__name__}", n)
        for key in ("id", "reference"):
            if key not in row:
                raise c.fail(f"missing field `{key}`", n)
        c.add(row["id"], row.get("prediction"), row["reference"], row.get("split"), n)


def _read_csv(text: str, c: _Collector, _order: str) -> None:
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise SourceError("empty CSV file", c.out.path) from None
    except csv.Error as exc:
        raise c.fail(f"bad CSV: {exc}", 1) from None
    missing = [k for k in ("id", "reference", "prediction") if k not in header]
    if missing:
        raise c.fail(f"CSV header lacks {', '.join(missing)} (has {', '.join(header) or 'nothing'})", 1)
    col = {k: header.index(k) for k in ("id", "reference", "prediction")}
    col_split = header.index("split") if "split" in header else None
    start = reader.line_num + 1
    while True:
        try:
            row = next(reader)
        except StopIteration:
            break
        except csv.Error as exc:
            raise c.fail(f"bad CSV: {exc}", start) from None
        n, start = start, reader.line_num + 1
        if not any(cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise c.fail(f"{len(row)} fields, the header has {len(header)}", n)
        reference: Any = row[col["reference"]]
        if reference.lstrip().startswith("["):
            try:
                reference = json.loads(reference)
            except json.JSONDecodeError as exc:
                raise c.fail(f"`reference` starts with [ but is not a JSON list: {exc.msg}", n) from None
        split = row[col_split] if col_split is not None else None
        c.add(row[col["id"]], row[col["prediction"]], reference, split, n)


def _is_dashes(line: str) -> bool:
    return len(line.strip()) >= 3 and set(line.strip()) == {"-"}


def _read_txt(text: str, c: _Collector, order: str) -> None:
    lines = text.split("\n")
    lines = [s.removesuffix("\r") for s in lines]
    if lines and lines[-1] == "":
        lines.pop()  # the final newline
    starts: list[int] = []  # 0-based index of each block's first content line (its clip id)
    if any(_is_dashes(s) for s in lines):
        i = 0
        while i < len(lines):
            if not any(s.strip() for s in lines[i:]):
                break  # trailing blank lines
            if not _is_dashes(lines[i]):
                raise c.fail(f"expected a separator line of dashes, found {lines[i][:60]!r}", i + 1)
            if i + 3 >= len(lines) or any(_is_dashes(s) for s in lines[i + 1 : i + 4]):
                raise c.fail(
                    "block is cut short: a separator must be followed by 3 lines "
                    "(clip id, prediction, reference)",
                    i + 1,
                )
            starts.append(i + 1)
            i += 4
    else:
        i = 0
        while i < len(lines):
            if not lines[i].strip():
                i += 1
                continue
            j = i
            while j < len(lines) and lines[j].strip():
                j += 1
            if j - i != 3:
                raise c.fail(f"block has {j - i} line(s), expected 3 (clip id, prediction, reference)", i + 1)
            starts.append(i)
            i = j
    for s in starts:
        first, second = lines[s + 1].strip(), lines[s + 2].strip()
        prediction, reference = (first, second) if order == "prediction-first" else (second, first)
        if not reference:
            raise c.fail("empty reference", s + (3 if order == "prediction-first" else 2))
        c.add(lines[s], prediction, reference, None, s + 1)
