"""The command vocabulary: which words a label may use, and what ontology concept each names.

Built from an ontology by :func:`rsdata.ontology.load.vocabulary` (labels where
present, else the naming rule ``plastic_bottle`` ↔ ``PlasticBottle``), consumed
by the command grammar and the validator.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

MANIPULATOR = "manipulator"
OBJECT = "object"
FLUID = "fluid"
ACTION = "action"
RELATION = "relation"
NULL = "null"  # `empty` (as in `wam move empty`) and `none` (no action)
CATEGORIES = (MANIPULATOR, OBJECT, FLUID, ACTION, RELATION, NULL)


@dataclass(frozen=True)
class Vocabulary:
    """Words by category, each mapped to the ontology concept it names.

    ``concepts`` maps a canonical word to the local name of its ontology class
    (``plastic_bottle`` → ``PlasticBottle``); ``aliases`` maps other spellings
    to the canonical word (``wamarm`` → ``wam``, ``humanhand`` → ``human``).
    """

    words: Mapping[str, str]  # canonical word -> category
    concepts: Mapping[str, str] = field(default_factory=dict)
    aliases: Mapping[str, str] = field(default_factory=dict)
    source: str = ""
    missing: tuple[str, ...] = ()  # expected command words the ontology does not name
    properties: frozenset[str] = frozenset()  # object property names (the relations of kb triples)
    classes: frozenset[str] = frozenset()  # every class name (kb triples may name e.g. Plastic as `plastic`)

    def canonical(self, word: str) -> str | None:
        """The canonical spelling of ``word``, or ``None`` if it is not in the vocabulary."""
        if word in self.words:
            return word
        return self.aliases.get(word)

    def category(self, word: str) -> str | None:
        """Category of ``word`` (after aliasing), or ``None``."""
        canonical = self.canonical(word)
        return self.words.get(canonical) if canonical is not None else None

    def of(self, category: str) -> frozenset[str]:
        """Canonical words of one category."""
        return frozenset(w for w, c in self.words.items() if c == category)

    def __contains__(self, word: object) -> bool:
        return isinstance(word, str) and self.canonical(word) is not None
