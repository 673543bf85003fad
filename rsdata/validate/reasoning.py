"""Optional reasoning with HermiT (bundled with owlready2, needs Java): consistency and classification.

Off by default (``rsdata validate --reason``): the default checks need no Java.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import owlready2

from rsdata.annotations.records import ERROR, WARNING, Finding
from rsdata.ontology.load import load_ontology


def check_reasoning(ontology: Path) -> list[Finding]:
    """Findings for an inconsistent ontology and for classes no individual can belong to."""
    if shutil.which("java") is None:
        return [Finding(ERROR, "reasoning", "reasoning needs Java (HermiT), which is not on PATH", str(ontology), None,
                        hint="install a Java runtime, or validate without --reason")]
    onto = load_ontology(ontology)
    world = onto.world
    try:
        with onto:
            owlready2.sync_reasoner_hermit(world, infer_property_values=False, debug=0)
    except owlready2.OwlReadyInconsistentOntologyError:
        return [Finding(ERROR, "reasoning", "HermiT finds the ontology inconsistent", str(ontology), None,
                        hint="open it in Protégé and run the reasoner's explanation")]
    except (owlready2.OwlReadyJavaError, OSError) as exc:
        message = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        return [Finding(ERROR, "reasoning", f"HermiT failed: {message[:300]}", str(ontology), None)]
    return [
        Finding(WARNING, "reasoning", f"class {c.name} is unsatisfiable (equivalent to Nothing)", str(ontology), None,
                hint="a contradiction among its restrictions: check its disjointness and `only` axioms")
        for c in world.inconsistent_classes()
        if getattr(c, "name", "") != "Nothing"
    ]
