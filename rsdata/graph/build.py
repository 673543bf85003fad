"""The knowledge graph of one command: its command edges plus what the ontology says about its entities.

Command edges (provenance as given, default ``predicted``) follow the original code's chain reading
``e1 r1 e2 r2 … en`` of a label, relations named by the command word (the original's ``V2C_HOLD`` is
``hold``, ``V2C_WITH`` is ``with``); nodes are the ontology classes the words name (``wam`` → ``WAMArm``):

* ``grasp|hold|release X [with F]``: manipulator —action→ X, and X —with→ F;
* ``pour F from X to Y``: manipulator —pour→ F, F —from→ X, F —to→ Y (the fluid is what the action moves;
  the containers hang off it by the command's own relation words);
* ``move empty`` / V1 ``empty_move``: the manipulator node alone, no edge (it acts on nothing);
* ``none``: the empty graph.

Ontology edges (provenance ``queried``) for every entity E, read from the asserted axioms:
E —subclass_of→ S and S —has_subclass→ E for each named superclass S (also the named parts of an
``equivalent_to`` intersection), E —has_subclass→ C and C —subclass_of→ E for each direct subclass C,
E —p(q)→ F for each restriction ``p q F`` in ``is_a``/``equivalent_to`` (q ``some``, ``only``, ``value``,
``min n``…; unions give one edge per member), and one hop of inverse relations: K —p(q)→ E for every
class K with a restriction whose filler is E (``WAMArm —canGrasp(some)→ PlasticBottle``).
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import owlready2
from owlready2 import And, Ontology, Or, Restriction, ThingClass

from rsdata.annotations.grammar import Command, parse_command
from rsdata.graph.model import Edge, Graph, GraphError, Interval, Node, Provenance
from rsdata.ontology.load import load_ontology, vocabulary
from rsdata.ontology.vocabulary import Vocabulary

__all__ = ["OntologyIndex", "command_graph", "index", "parse_or_raise", "query_edges"]

_QUANT = {owlready2.SOME: "some", owlready2.ONLY: "only", owlready2.VALUE: "value",
          owlready2.EXACTLY: "exactly", owlready2.MIN: "min", owlready2.MAX: "max"}
_ROLES = {"object": "object", "fluid": "fluid", "source": "object", "target": "object", "with": "fluid"}
_Fact = tuple[str, str, str, "str | None"]  # source, relation, target, quantifier


def _quantifier(r: Restriction) -> str:
    q = _QUANT.get(r.type, str(r.type))
    return f"{q} {r.cardinality}" if r.type in (owlready2.EXACTLY, owlready2.MIN, owlready2.MAX) else q


def _fillers(value: object) -> Iterator[str]:
    """Names of the named classes/individuals a restriction points at (unions flattened)."""
    if isinstance(value, Or):
        for v in value.Classes:
            yield from _fillers(v)
    elif isinstance(value, (ThingClass, owlready2.Thing)):
        yield value.name


def _prop(r: Restriction) -> str:
    p = r.property
    return f"inverse({p.property.name})" if isinstance(p, owlready2.Inverse) else str(getattr(p, "name", p))


def _axioms(cls: ThingClass) -> Iterator[object]:
    """Asserted superclass expressions: ``is_a`` and ``equivalent_to``, intersections opened up."""
    for expr in [*cls.is_a, *cls.equivalent_to]:
        yield from (expr.Classes if isinstance(expr, And) else (expr,))


def _facts(cls: ThingClass) -> Iterator[_Fact]:
    """The outgoing facts of one class (superclasses, subclasses, restrictions)."""
    for expr in _axioms(cls):
        if isinstance(expr, ThingClass) and expr is not owlready2.Thing:
            yield (cls.name, "subclass_of", expr.name, None)
            yield (expr.name, "has_subclass", cls.name, None)
        elif isinstance(expr, Restriction):
            yield from ((cls.name, _prop(expr), f, _quantifier(expr)) for f in _fillers(expr.value))
    for sub in cls.subclasses():
        yield (cls.name, "has_subclass", sub.name, None)
        yield (sub.name, "subclass_of", cls.name, None)


@dataclass(frozen=True)
class OntologyIndex:
    """A loaded ontology with its classes by name and the restrictions pointing at each class."""

    ontology: Ontology
    vocab: Vocabulary
    classes: dict[str, ThingClass]
    inverse: dict[str, list[_Fact]]  # target class name -> restriction facts pointing at it
    source: str = ""  # the ontology file (or IRI), for located errors

    def facts(self, name: str) -> list[_Fact]:
        """Everything the ontology asserts about ``name`` and one hop of inverse restrictions."""
        cls = self.classes.get(name)
        out = list(dict.fromkeys(_facts(cls))) if cls is not None else []
        return out + [f for f in self.inverse.get(name, []) if f not in out]


def _build_index(onto: Ontology, source: str = "") -> OntologyIndex:
    ontos = list(onto.indirectly_imported_ontologies())
    classes: dict[str, ThingClass] = {}
    for cls in sorted((c for o in ontos for c in o.classes()), key=lambda c: c.iri):
        classes.setdefault(cls.name, cls)
    inverse: dict[str, list[_Fact]] = {}
    for cls in classes.values():
        for expr in _axioms(cls):
            if isinstance(expr, Restriction):
                for f in _fillers(expr.value):
                    inverse.setdefault(f, []).append((cls.name, _prop(expr), f, _quantifier(expr)))
    return OntologyIndex(onto, vocabulary(onto), classes, inverse, source or onto.base_iri)


@functools.lru_cache(maxsize=8)
def _index_file(path: str, mtime_ns: int) -> OntologyIndex:
    return _build_index(load_ontology(path), path)


def index(ontology: str | Path | Ontology | OntologyIndex) -> OntologyIndex:
    """The (cached, for a file) index of an ontology file or loaded ontology."""
    if isinstance(ontology, OntologyIndex):
        return ontology
    if isinstance(ontology, Ontology):
        return _build_index(ontology)
    path = Path(ontology).resolve()
    return _index_file(str(path), path.stat().st_mtime_ns if path.is_file() else 0)


def parse_or_raise(text: str, vocab: Vocabulary, source: str | None = None) -> Command:
    """The parsed command, or a :class:`GraphError` naming the first problem's word and position."""
    parsed = parse_command(text, vocab)
    if isinstance(parsed, Command):
        return parsed
    words, first = text.split(), parsed[0]
    where = (f"word {first.token + 1} `{words[first.token]}`, column {first.column}"
             if first.token is not None and first.token < len(words) else "end of the label")
    hint = f" (hint: {first.hint})" if first.hint else ""
    error = GraphError(f"command `{text}`: [{first.check}] {first.message}{hint}",
                       source or vocab.source or None, where)
    error.problems = parsed  # type: ignore[attr-defined]
    raise error


def query_edges(idx: OntologyIndex, names: list[str], interval: Interval = (0, 0)) -> list[Edge]:
    """The ``queried`` ontology edges about each named entity."""
    facts = dict.fromkeys(f for n in names for f in idx.facts(n))
    return [Edge(s, r, t, "queried", q, (interval,)) for s, r, t, q in facts]


def command_graph(text: str, ontology_path: str | Path | Ontology | OntologyIndex,
                  provenance: Provenance = "predicted", interval: Interval = (0, 0)) -> Graph:
    """The graph of one command label over one frame interval (see the module docstring)."""
    idx = index(ontology_path)
    vocab = idx.vocab
    command = parse_or_raise(text, vocab, idx.source)
    graph = Graph()
    if command.action == "none":
        return graph

    def node(word: str, kind: str) -> str:
        name = vocab.concepts.get(word, word)
        return graph.add_node(Node(name, name, kind)).id

    def edge(source: str, relation: str, target: str) -> None:
        graph.add_edge(Edge(source, relation, target, provenance, None, (interval,)))

    agent = node(command.manipulator, "manipulator")
    args = {role: node(word, _ROLES.get(role, "object")) for role, word in command.args.items()
            if command.action not in ("move", "empty_move")}
    if command.action == "pour":
        edge(agent, "pour", args["fluid"])
        edge(args["fluid"], "from", args["source"])
        edge(args["fluid"], "to", args["target"])
    elif "object" in args:
        edge(agent, command.action, args["object"])
        if "with" in args:
            edge(args["object"], "with", args["with"])
    for e in query_edges(idx, [agent, *args.values()], interval):
        graph.add_edge(e)
    return graph
