"""Reasoned edges: HermiT classifies each scene of a graph into the ontology's contexts.

Each distinct interval of the graph's command edges is a scene: an individual of
``Context`` that ``hasAction`` an individual of each action class said then (and
``hasContainerAtScene`` the objects acted on). HermiT (via owlready2, needs Java)
infers its types; every context it is classified into becomes an edge
``Scene@a-b —is_a→ PourContext`` with provenance ``reasoned``. This needs defined
contexts (``equivalent_to``), as the project's ontology has; the published one
only states necessary conditions, so nothing is inferred from it.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import owlready2

from rsdata.errors import GraphError
from rsdata.graph.model import Edge, Graph, Node
from rsdata.ontology.load import load_ontology, vocabulary
from rsdata.ontology.vocabulary import ACTION

COMMAND = ("predicted", "annotated")


def reason_contexts(graph: Graph, ontology: Path) -> list[Edge]:
    """Classify the graph's scenes with HermiT; add and return the reasoned ``is_a`` edges."""
    if shutil.which("java") is None:
        raise GraphError("reasoning needs Java (HermiT), which is not on PATH", ontology)
    vocab = vocabulary(ontology)
    scenes: dict[tuple[int, int], list[Edge]] = {}
    for e in graph.edges.values():
        if e.provenance in COMMAND and e.relation in vocab.concepts and vocab.category(e.relation) == ACTION:
            for interval in e.intervals:
                scenes.setdefault(interval, []).append(e)
    if not scenes:
        return []
    onto = load_ontology(ontology)
    individuals = {}
    with onto:
        for n, (interval, edges) in enumerate(sorted(scenes.items())):
            scene = onto.Context(f"scene_{n}")
            for k, e in enumerate(edges):
                act = onto[vocab.concepts[e.relation]](f"scene_{n}_act_{k}")
                scene.hasAction.append(act)
                target = onto[e.target]
                if target is not None and onto.Container in target.ancestors():
                    scene.hasContainerAtScene.append(target(f"scene_{n}_obj_{k}"))
            individuals[interval] = scene
        try:
            owlready2.sync_reasoner_hermit(onto.world, infer_property_values=False, debug=0)
        except owlready2.OwlReadyInconsistentOntologyError:
            raise GraphError("HermiT finds the scenes inconsistent with the ontology", ontology) from None
    added = []
    for interval, scene in individuals.items():
        contexts = [c for c in scene.is_a if isinstance(c, owlready2.ThingClass) and c.name not in ("Context", "Thing")]
        for context in contexts:
            node = f"Scene@{interval[0]}-{interval[1]}"
            graph.add_node(Node(node, node, "individual"))
            added.append(graph.add_edge(Edge(node, "is_a", context.name, "reasoned", None, (interval,))))
    return added
