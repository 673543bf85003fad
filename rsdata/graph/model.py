"""The knowledge-graph model: nodes, provenance-tagged edges with frame intervals, and a mergeable graph.

A graph is what the original robot_semantics code drew for one command (command edges plus the ontology
facts about its entities), extended with *where it came from* (``provenance``) and *when* it held
(``intervals``: inclusive frame ranges), so graphs of consecutive segments merge into one episode graph.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Literal

from rsdata.annotations.records import Finding
from rsdata.errors import GraphError

Provenance = Literal["predicted", "annotated", "queried", "reasoned"]
PROVENANCES: tuple[Provenance, ...] = ("predicted", "annotated", "queried", "reasoned")
Interval = tuple[int, int]
EdgeKey = tuple[str, str, str, str, "str | None"]

# Node kinds: command roles first (they win over the generic ones when a node is added twice).
COMMAND_KINDS = ("manipulator", "object", "fluid", "null")
GENERIC_KINDS = ("class", "individual")



@dataclass(frozen=True)
class Node:
    """One entity: ``id`` the ontology class (or individual) name, ``kind`` a command role or ``class``."""

    id: str
    label: str
    kind: str = "class"


@dataclass(frozen=True)
class Edge:
    """``source —relation(quantifier)→ target``; ``intervals`` are sorted, disjoint inclusive frame ranges."""

    source: str
    relation: str
    target: str
    provenance: Provenance
    quantifier: str | None = None
    intervals: tuple[Interval, ...] = ()

    @property
    def key(self) -> EdgeKey:
        """Identity of the edge regardless of when it held."""
        return (self.source, self.relation, self.target, self.provenance, self.quantifier)


def merge_intervals(intervals: Iterable[Interval]) -> tuple[Interval, ...]:
    """Sort and join overlapping or adjacent (``end + 1 == start``) inclusive ranges."""
    out: list[list[int]] = []
    for start, end in sorted((min(a, b), max(a, b)) for a, b in intervals):
        if out and start <= out[-1][1] + 1:
            out[-1][1] = max(out[-1][1], end)
        else:
            out.append([start, end])
    return tuple((a, b) for a, b in out)


@dataclass
class Graph:
    """Nodes by id, edges by :attr:`Edge.key` (insertion order kept), and findings about the episode."""

    nodes: dict[str, Node] = field(default_factory=dict)
    edges: dict[EdgeKey, Edge] = field(default_factory=dict)
    findings: list[Finding] = field(default_factory=list)

    def add_node(self, node: Node) -> Node:
        """Add a node; a command role replaces a generic kind (``class``) seen before."""
        old = self.nodes.get(node.id)
        if old is None or (old.kind in GENERIC_KINDS and node.kind not in GENERIC_KINDS):
            self.nodes[node.id] = node
        return self.nodes[node.id]

    def add_edge(self, edge: Edge) -> Edge:
        """Add an edge (its end nodes as ``class`` if unknown); seen again, its intervals are joined."""
        if edge.provenance not in PROVENANCES:
            raise GraphError(f"unknown provenance {edge.provenance!r} (one of {', '.join(PROVENANCES)})")
        for end in (edge.source, edge.target):
            if end not in self.nodes:
                self.add_node(Node(end, end))
        old = self.edges.get(edge.key)
        spans = (*old.intervals, *edge.intervals) if old else edge.intervals
        self.edges[edge.key] = new = replace(edge, intervals=merge_intervals(spans))
        return new

    def merge(self, other: Graph) -> Graph:
        """Add every node, edge and finding of ``other`` into this graph (in place); returns ``self``."""
        for node in other.nodes.values():
            self.add_node(node)
        for edge in other.edges.values():
            self.add_edge(edge)
        self.findings.extend(f for f in other.findings if f not in self.findings)
        return self

    def triples(self) -> set[tuple[str, str, str, str | None]]:
        """``(source, relation, target, quantifier)`` of every edge, any provenance."""
        return {(e.source, e.relation, e.target, e.quantifier) for e in self.edges.values()}

    def by_provenance(self, provenance: Provenance) -> list[Edge]:
        """The edges of one provenance."""
        return [e for e in self.edges.values() if e.provenance == provenance]

    def __len__(self) -> int:
        return len(self.edges)
