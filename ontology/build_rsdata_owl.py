"""Generate ``ontology/rsdata.owl``: the published RS-RGBD ontology plus rsdata's additions.

Why a script: the published ``object_onto.owl`` (Protégé RDF/XML) is copied in
verbatim, so every published class, property, individual, restriction and
disjointness axiom stays exactly as it was; the additions (actions, contexts,
command words, commonsense axioms) are generated from the tables below.

Run ``python ontology/build_rsdata_owl.py`` to regenerate. The published axioms
come from ``../shared/fixtures/.../object_onto.owl`` when present, else from the
marked block of the existing ``rsdata.owl`` (so the output never depends on the
network and stays self-contained: no owl:imports).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from xml.sax.saxutils import escape

HERE = Path(__file__).resolve().parent
OUT = HERE / "rsdata.owl"
PUBLISHED = HERE.parents[1] / "shared/fixtures/cjiang2+robot_semantics/data/RS-RGBD/object_onto.owl"
BASE = "http://www.semanticweb.org/zone/ontologies/2019/11/object_onto"
O = BASE + "#"
RS = BASE + "/rsdata#"
OWL = "http://www.w3.org/2002/07/owl#"
XSD = "http://www.w3.org/2001/XMLSchema#"
BEGIN = "<!-- BEGIN published object_onto.owl axioms (verbatim; do not edit) -->"
END = "<!-- END published object_onto.owl axioms -->"

# The command words of the RS-RGBD vocabulary that name a class by the rule
# plastic_bottle <-> PlasticBottle (V2 release, plus V1's and the bare fluids).
ENTITY_WORDS = (  # noqa: SIM905
    "beverage blender_cup centric_bowl centric_mug cereal_box cereal_flake cold_milk cold_oil cold_water "
    "glass_cup glass_mug glass_water_kettle hard_bottle hard_water_kettle hot_milk hot_water iron_pan iron_pot "
    "milk_can oil_bottle paper_cup pasta pasta_box plastic_bottle rice rice_bag water milk"
).split()
WORDS: dict[str, tuple[str, ...]] = {
    **{"".join(p.capitalize() for p in w.split("_")): (w,) for w in ENTITY_WORDS},
    "WAMArm": ("wam", "wamarm"),
    "HumanHand": ("human", "humanhand"),
    "Grasp": ("grasp",), "Hold": ("hold",), "Pour": ("pour",), "Release": ("release",),
    "Move": ("move",), "EmptyMove": ("empty_move",),
    "NullEntity": ("empty",), "NoAction": ("none",),
    "hasSourceContainer": ("from",), "hasTargetContainer": ("to",), "hasContent": ("with",),
}

GRASPABLE_BY_WAM = "BlenderCup|CentricMug|GlassCup|GlassMug|HardBottle|MilkCan|PlasticBottle|PlasticCup"
GRASPABLE_BY_KINOVA = "CentricMug|GlassCup|GlassMug|HardBottle|MilkCan|PaperCup|PlasticBottle|PlasticCup"

# name -> (comment, axioms); an axiom is a parent class, "=X" (equivalent; X may be A|B),
# "==A & p some X" (a defined class: equivalent to A and p some X, so a reasoner classifies scenes),
# "p some X", "p only A|B" or "p value true". Published classes only gain axioms.
CLASSES: dict[str, tuple[str, tuple[str, ...]]] = {
    "DomainContext": ("Alias of the published top class Context (the thesis calls it DomainContext).", ("=Context",)),
    "DomainAction": ("What a manipulator does in a frame: the action word of a command.", ("hasActor only Operator",)),
    "Grasp": ("Take hold of a container (`wam grasp plastic_bottle`).",
              ("DomainAction", "hasActor some Operator", "actsOn some Container")),
    "Hold": ("Keep a grasped container (`wam hold milk_can`, V2: `... with water`).",
             ("DomainAction", "hasActor some Operator", "actsOn some Container")),
    "Pour": ("Pour a pourable food from one container into another (`... pour cold_water from A to B`).",
             ("DomainAction", "hasActor some Operator", "hasPouredFood some PourableFood",
              "hasSourceContainer some Container", "hasTargetContainer some Container")),
    "Release": ("Let go of a container.", ("DomainAction", "hasActor some Operator", "actsOn some Container")),
    "Move": ("Move the manipulator (V2 `wam move empty`).", ("DomainAction", "hasActor some Operator")),
    "EmptyMove": ("A move with nothing in the manipulator (V1 `wamarm empty_move`, V2 `wam move empty`).",
                  ("Move", "actsOn some NullEntity")),
    "Point": ("Point at a container (task human_point_and_intend).", ("DomainAction", "hasActor some Operator")),
    "Intend": ("Show the intention to act on a container (task wam_point_and_intend).",
               ("DomainAction", "hasActor some Operator")),
    "NoAction": ("No action happens in the frame (label `none`).", ("DomainAction",)),
    "NullEntity": ("The null entity `empty` of `wam move empty`: nothing is held.", ("DomainThing",)),
    "PourableFood": ("Food that a Pour may move: fluids, and pasta (the published PourContext admits Pasta).",
                     ("=FluidFood|Pasta",)),
    "CerealFlake": ("Cereal flakes, poured from a cereal box (word cereal_flake).", ("Cereal",)),
    "OilBottle": ("A plastic bottle holding oil (the published individuals OilBottle1/2).",
                  ("PlasticBottle", "hasFoodInsideGeneric some Oil")),
    "GraspContext": ("A scene in which something is grasped.", ("Context", "hasAction some Grasp", "==Context & hasAction some Grasp")),
    "HoldContext": ("A scene in which a container is held.", ("Context", "hasAction some Hold", "==Context & hasAction some Hold")),
    "ReleaseContext": ("A scene in which a container is released.", ("Context", "hasAction some Release", "==Context & hasAction some Release")),
    "MoveContext": ("A scene in which the manipulator moves.", ("Context", "hasAction some Move", "==Context & hasAction some Move")),
    "PointContext": ("A scene of pointing and intending.", ("Context", "hasAction some Point", "==Context & hasAction some Point")),
    "SceneContext": ("The generic scene: a manipulator and containers present, any action.",
                     ("Context", "hasManipulatorAtScene some Operator", "hasAction only DomainAction")),
    # commonsense on published classes
    "Container": ("", ("isGraspableBy some HumanHand",)),
    "WAMArm": ("", ("canGrasp only " + GRASPABLE_BY_WAM,)),
    "KinovaArm": ("", ("canGrasp only " + GRASPABLE_BY_KINOVA,)),
    "PourContext": ("", ("hasAction some Pour", "==Context & hasAction some Pour")),
    "Mug": ("", ("hasHandles value true",)),
    "WaterKettle": ("", ("hasHandles value true",)),
    "Pan": ("", ("hasHandles value true",)),
    "Pot": ("", ("hasHandles value true",)),
}

# name -> (comment, parent, domain, range, inverse)
OBJECT_PROPERTIES: dict[str, tuple[str, str, str, str, str]] = {
    "topActionRoleProperty": ("Parent of the roles that an action's participants play.", "", "", "", ""),
    "hasAction": ("The action happening in a context.", "topContextClassProperty", "Context", "DomainAction", ""),
    "hasActor": ("The manipulator performing an action.", "topActionRoleProperty", "DomainAction", "Operator", ""),
    "actsOn": ("The thing an action is applied to (the command's object).", "topActionRoleProperty",
               "DomainAction", "DomainThing", ""),
    "hasPouredFood": ("The food a Pour moves.", "topActionRoleProperty", "Pour", "Food", ""),
    "hasSourceContainer": ("The container a Pour pours from (word `from`).", "topActionRoleProperty",
                           "Pour", "Container", ""),
    "hasTargetContainer": ("The container a Pour pours into (word `to`).", "topActionRoleProperty",
                           "Pour", "Container", ""),
    "hasContent": ("What a held container contains (word `with`, V2).", "hasFoodInsideGeneric",
                   "Container", "Food", ""),
    "hasContainerAtScene": ("A container present in the scene.", "hasEntityPresented", "Context", "Container", ""),
    "hasManipulatorAtScene": ("A manipulator present in the scene.", "hasEntityPresented", "Context", "Operator", ""),
    "hasFoodAtScene": ("A food present in the scene.", "hasEntityPresented", "Context", "Food", ""),
}
DATA_PROPERTIES = {"hasHandles": ("Whether a container has handles.", "Container", XSD + "boolean")}
DISJOINT = (
    ("Context", "DomainAction", "DomainThing", "Partition"),
    ("Container", "Food", "NullEntity", "Operator"),
    ("Grasp", "Hold", "Intend", "Move", "NoAction", "Point", "Pour", "Release"),
)

HEADER = f"""<?xml version="1.0"?>
<!--
  rsdata.owl: the Robot Semantics Dataset (RS-RGBD) ontology of the rsdata toolkit.
  Generated by ontology/build_rsdata_owl.py; do not edit by hand.

  A compatible superset of the published object_onto.owl (same base IRI, so
  every name means the same; its axioms are copied verbatim in the marked block).

  Command words: each concept a label word names carries the word in the
  annotation property rsdata:commandWord ({RS}commandWord),
  one value per spelling (WAMArm: "wam", "wamarm"). rdfs:label is left for
  human-readable names; rsdata's loader accepts command words in either.
  Relation words (from, to, with) annotate the object properties they name.
  DomainContext is owl:equivalentClass to the published top class Context.
-->
<rdf:RDF xmlns="{O}"
     xml:base="{BASE}"
     xmlns:owl="{OWL}"
     xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#"
     xmlns:xml="http://www.w3.org/XML/1998/namespace"
     xmlns:xsd="{XSD}"
     xmlns:rdfs="http://www.w3.org/2000/01/rdf-schema#"
     xmlns:rsdata="{RS}">
    <owl:Ontology rdf:about="{BASE}">
        <owl:versionInfo>rsdata 1.0</owl:versionInfo>
        <rdfs:comment>RS-RGBD ontology: the published object_onto (Jiang, 2019) extended by rsdata with actions
(DomainAction), contexts, command words (rsdata:commandWord) and the commonsense the label validator checks.</rdfs:comment>
    </owl:Ontology>

    <owl:AnnotationProperty rdf:about="{RS}commandWord">
        <rdfs:comment>A word of the RS-RGBD command language that names this concept.</rdfs:comment>
    </owl:AnnotationProperty>
"""


def published_core() -> str:
    """The published ontology's axioms, from the fixture or from the existing output."""
    if PUBLISHED.is_file():
        text = PUBLISHED.read_text(encoding="utf-8")
        match = re.search(r"<owl:Ontology rdf:about=\"[^\"]*\"\s*/>(.*)</rdf:RDF>", text, re.DOTALL)
        if match is None or "owl:imports" in text:
            sys.exit(f"{PUBLISHED}: unexpected layout (no self-closed owl:Ontology, or imports)")
        return match.group(1).strip()
    if OUT.is_file():
        text = OUT.read_text(encoding="utf-8")
        return text[text.index(BEGIN) + len(BEGIN) : text.index(END)].strip()
    sys.exit(f"neither {PUBLISHED} nor {OUT} exists: nothing to copy the published axioms from")


def iri(name: str) -> str:
    """Full IRI of a local name (owl:Thing and XSD names pass through)."""
    return name if name.startswith("http") else O + name


def filler(names: str, indent: str) -> str:
    """A named class, or an anonymous union of A|B|..."""
    parts = names.split("|")
    if len(parts) == 1:
        return f' rdf:resource="{iri(parts[0])}"/>'
    members = "".join(f'{indent}        <rdf:Description rdf:about="{iri(p)}"/>\n' for p in parts)
    return (f">\n{indent}<owl:Class>\n{indent}    <owl:unionOf rdf:parseType=\"Collection\">\n{members}"
            f"{indent}    </owl:unionOf>\n{indent}</owl:Class>\n")


def axiom(text: str) -> str:
    """One rdfs:subClassOf / owl:equivalentClass element from the mini-syntax."""
    pad = " " * 8
    if text.startswith("=="):  # a defined class: "==A & p some X" (equivalent to the intersection)
        named, restriction = (t.strip() for t in text[2:].split("&", 1))
        prop, _some, value = restriction.split(" ", 2)
        i = pad + " " * 12
        return (f"{pad}<owl:equivalentClass>\n{pad}    <owl:Class>\n{pad}        <owl:intersectionOf rdf:parseType=\"Collection\">\n"
                f'{i}<rdf:Description rdf:about="{iri(named)}"/>\n{i}<owl:Restriction>\n'
                f'{i}    <owl:onProperty rdf:resource="{iri(prop)}"/>\n{i}    <owl:someValuesFrom rdf:resource="{iri(value)}"/>\n'
                f"{i}</owl:Restriction>\n{pad}        </owl:intersectionOf>\n{pad}    </owl:Class>\n{pad}</owl:equivalentClass>\n")
    if text.startswith("="):
        body = filler(text[1:], pad + "    ")
        return f"{pad}<owl:equivalentClass{body}" + ("" if body.endswith("/>") else f"{pad}</owl:equivalentClass>") + "\n"
    if " " not in text:
        return f'{pad}<rdfs:subClassOf rdf:resource="{iri(text)}"/>\n'
    prop, kind, value = text.split(" ", 2)
    inner = pad + " " * 8
    if kind == "value":
        body = f'{inner}<owl:hasValue rdf:datatype="{XSD}boolean">{value}</owl:hasValue>\n'
    else:
        tag = {"some": "owl:someValuesFrom", "only": "owl:allValuesFrom"}[kind]
        rest = filler(value, inner + "    ")
        body = f"{inner}<{tag}{rest}" + ("\n" if rest.endswith("/>") else f"{inner}</{tag}>\n")
    return (f"{pad}<rdfs:subClassOf>\n{pad}    <owl:Restriction>\n"
            f'{inner}<owl:onProperty rdf:resource="{iri(prop)}"/>\n{body}'
            f"{pad}    </owl:Restriction>\n{pad}</rdfs:subClassOf>\n")


def annotations(name: str, comment: str) -> str:
    """commandWord values and an rdfs:comment."""
    out = "".join(f"        <rsdata:commandWord>{w}</rsdata:commandWord>\n" for w in WORDS.get(name, ()))
    if comment:
        out += f"        <rdfs:comment>{escape(comment)}</rdfs:comment>\n"
    return out


def block(kind: str, name: str, body: str) -> str:
    """One Protégé-style entity block."""
    return f"\n    <!-- {iri(name)} -->\n\n    <{kind} rdf:about=\"{iri(name)}\">\n{body}    </{kind}>\n"


def additions() -> str:
    """Everything rsdata adds to the published ontology."""
    out = ["\n    <!-- rsdata additions: object properties -->\n"]
    for name, (comment, parent, domain, rng, inverse) in OBJECT_PROPERTIES.items():
        body = f'        <rdfs:subPropertyOf rdf:resource="{iri(parent) if parent else OWL + "topObjectProperty"}"/>\n'
        body += f'        <owl:inverseOf rdf:resource="{iri(inverse)}"/>\n' if inverse else ""
        body += f'        <rdfs:domain rdf:resource="{iri(domain)}"/>\n' if domain else ""
        body += f'        <rdfs:range rdf:resource="{iri(rng)}"/>\n' if rng else ""
        out.append(block("owl:ObjectProperty", name, body + annotations(name, comment)))
    out.append("\n    <!-- rsdata additions: data properties -->\n")
    for name, (comment, domain, rng) in DATA_PROPERTIES.items():
        body = f'        <rdfs:domain rdf:resource="{iri(domain)}"/>\n        <rdfs:range rdf:resource="{rng}"/>\n'
        out.append(block("owl:DatatypeProperty", name, body + annotations(name, comment)))
    out.append("\n    <!-- rsdata additions: classes, and axioms and command words on published classes -->\n")
    named = set(CLASSES)
    for name in sorted(named | {n for n in WORDS if n[0].isupper()}):
        comment, axioms = CLASSES.get(name, ("", ()))
        out.append(block("owl:Class", name, "".join(axiom(a) for a in axioms) + annotations(name, comment)))
    out.append("\n    <!-- rsdata additions: disjointness -->\n")
    for group in DISJOINT:
        members = "".join(f'            <rdf:Description rdf:about="{iri(n)}"/>\n' for n in group)
        out.append(f'\n    <rdf:Description>\n        <rdf:type rdf:resource="{OWL}AllDisjointClasses"/>\n'
                   f'        <owl:members rdf:parseType="Collection">\n{members}        </owl:members>\n'
                   f"    </rdf:Description>\n")
    return "".join(out)


def render() -> str:
    """The full text of rsdata.owl."""
    return f"{HEADER}\n    {BEGIN}\n\n    {published_core()}\n\n    {END}\n{additions()}</rdf:RDF>\n"


def main() -> None:
    """Write rsdata.owl."""
    text = render()
    OUT.write_text(text, encoding="utf-8")
    print(f"wrote {OUT} ({len(text):,} bytes)")


if __name__ == "__main__":
    main()
