"""Leakage checks of a split assignment: what would make an evaluation number meaningless.

A check never trusts how the assignment was made: it looks at the splits as they
are (the same rules apply to splits read back from a manifest).
"""

from __future__ import annotations

from collections import defaultdict

from rsdata.annotations.records import ERROR, Finding
from rsdata.splits.assign import Assignment, reference_objects

UNKNOWN = "unknown"  # the split of objects never seen in training


def _where(assignment: Assignment) -> str | None:
    return str(assignment.dataset) if assignment.dataset is not None else None


def _rules_file(assignment: Assignment) -> str | None:
    return str(assignment.rules.path) if assignment.rules.path is not None else None


def _rule_line(assignment: Assignment, split: str) -> int | None:
    return next((r.line for r in assignment.rules.rules if r.split == split), None)


def check_overlap(assignment: Assignment) -> list[Finding]:
    """An episode in two splits (a non-exclusive rule added it to a second one)."""
    holders: dict[str, list[str]] = defaultdict(list)
    for name, episodes in sorted(assignment.splits.items()):
        for e in episodes:
            holders[e].append(name)
    return [
        Finding(ERROR, "split-overlap", f"episode `{e}` is in {len(names)} splits: {', '.join(names)}",
                _rules_file(assignment), _rule_line(assignment, names[-1]), e,
                hint="make the rule exclusive (`exclusive = true`) or narrow its clauses")
        for e, names in sorted(holders.items()) if len(names) > 1
    ]


def check_coverage(assignment: Assignment) -> list[Finding]:
    """Every dataset episode is in a split, and every split episode is in the dataset."""
    assigned = {e for eps in assignment.splits.values() for e in eps}
    dataset = set(assignment.dataset_episodes)
    findings = [
        Finding(ERROR, "split-missing", f"episode `{e}` is in no split", _where(assignment), None, e,
                hint="re-run `rsdata splits` after ingesting")
        for e in sorted(dataset - assigned)
    ]
    findings += [
        Finding(ERROR, "split-stale", f"split episode `{e}` is not in the dataset", _where(assignment), None, e,
                hint="re-run `rsdata splits` to drop it")
        for e in sorted(assigned - dataset)
    ]
    return findings


def check_unknown_objects(assignment: Assignment, unknown: str = UNKNOWN) -> list[Finding]:
    """No object that only the ``unknown`` split should show (absent from the reference set) in train."""
    default = assignment.rules.default
    facts = assignment.facts
    known = reference_objects(assignment.splits, facts, default)
    novel: dict[str, list[str]] = defaultdict(list)  # novel object -> unknown episodes showing it
    for e in assignment.splits.get(unknown, ()):
        for obj in sorted(facts[e].objects - known if e in facts else ()):
            novel[obj].append(e)
    findings = []
    for e in assignment.splits.get(default, ()):
        seen = sorted(facts[e].objects & set(novel)) if e in facts else []
        if not seen:
            continue
        shown = "; ".join(f"`{o}` (in {', '.join(novel[o][:2])}{', …' if len(novel[o]) > 2 else ''})" for o in seen)
        findings.append(Finding(
            ERROR, "unknown-object-in-train", f"{default} episode `{e}` shows {unknown}-split objects: {shown}",
            _rules_file(assignment), _rule_line(assignment, unknown), e,
            hint=f"add a clause to the `{unknown}` rule that catches `{e}`, e.g. {{ novel_objects = true }}"))
    return findings


def check_leaks(assignment: Assignment) -> list[Finding]:
    """Every leakage finding: overlap, coverage, unknown objects seen in training."""
    return [*check_overlap(assignment), *check_coverage(assignment), *check_unknown_objects(assignment)]
