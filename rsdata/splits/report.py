"""Split statistics as in the thesis's table: videos and images per split and manipulator.

Images are colour frames (the ``color_frames`` of each episode), as the thesis counts
RGB images.
"""

from __future__ import annotations

from typing import Any

from rsdata.annotations.records import Finding
from rsdata.splits.assign import Assignment


def split_rows(assignment: Assignment, only: str | None = None) -> list[dict[str, Any]]:
    """One row per (split, manipulator): ``split``, ``manipulator``, ``videos``, ``images``; rules order."""
    rows = []
    for name, episodes in assignment.splits.items():
        if only is not None and name != only:
            continue
        by_hand: dict[str, list[int]] = {}
        for e in episodes:
            f = assignment.facts[e]
            by_hand.setdefault(f.manipulator or "-", []).append(f.images)
        for hand in sorted(by_hand):
            rows.append({"split": name, "manipulator": hand, "videos": len(by_hand[hand]),
                         "images": sum(by_hand[hand])})
        if not episodes:
            rows.append({"split": name, "manipulator": "-", "videos": 0, "images": 0})
    return rows


def split_summary(assignment: Assignment, only: str | None = None) -> dict[str, dict[str, Any]]:
    """Per split: its sorted episodes, video and image totals, and the rows per manipulator."""
    rows = split_rows(assignment, only)
    out: dict[str, dict[str, Any]] = {}
    for name, episodes in assignment.splits.items():
        if only is not None and name != only:
            continue
        mine = [r for r in rows if r["split"] == name and r["videos"]]
        out[name] = {
            "episodes": list(episodes),
            "videos": len(episodes),
            "images": sum(assignment.facts[e].images for e in episodes),
            "by_manipulator": {r["manipulator"]: {"videos": r["videos"], "images": r["images"]} for r in mine},
        }
    return out


def report_json(assignment: Assignment, findings: list[Finding] | None = None,
                only: str | None = None) -> dict[str, Any]:
    """The whole report as JSON-ready data (``findings`` is ``None`` when the check did not run)."""
    rules = assignment.rules
    data: dict[str, Any] = {
        "dataset": str(assignment.dataset) if assignment.dataset else None,
        "rules": str(rules.path) if rules.path else None,
        "rules_sha256": rules.sha256,
        "splits": split_summary(assignment, only),
    }
    if findings is not None:
        data["findings"] = [
            {"severity": f.severity, "check": f.check, "message": f.message, "file": f.file, "line": f.line,
             "episode": f.episode, "hint": f.hint}
            for f in findings
        ]
    return data
