"""Command tokens: the words of the ontology's vocabulary as integer ids, for seq2seq models.

Ids 0–3 are ``<pad>``, ``<bos>``, ``<eos>``, ``<unk>``; the words follow in sorted
order, so the same ontology always gives the same ids. Labels are normalised to
one release's spelling (V2 by default) before encoding.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from rsdata.annotations.grammar import normalize
from rsdata.ontology.vocabulary import Vocabulary

SPECIALS = ("<pad>", "<bos>", "<eos>", "<unk>")
PAD, BOS, EOS, UNK = range(4)
MAX_WORDS = 10  # the thesis: commands of up to 10 words


@dataclass(frozen=True)
class Tokenizer:
    """Maps command words to ids and back."""

    words: tuple[str, ...]
    version: str = "v2"

    @classmethod
    def from_vocabulary(cls, vocab: Vocabulary, version: str = "v2") -> Tokenizer:
        """Every canonical word of ``vocab`` (aliases map to their canonical word)."""
        return cls(tuple(sorted(vocab.words)), version)

    @property
    def itos(self) -> tuple[str, ...]:
        """Id → token."""
        return SPECIALS + self.words

    def encode(self, text: str, max_words: int = MAX_WORDS) -> list[int]:
        """``<bos> w1 … wn <eos>`` padded with ``<pad>`` to ``max_words + 2`` ids."""
        stoi = {w: i for i, w in enumerate(self.itos)}
        words = normalize(text, self.version).split()[:max_words]
        ids = [BOS, *(stoi.get(w, UNK) for w in words), EOS]
        return ids + [PAD] * (max_words + 2 - len(ids))

    def decode(self, ids: Sequence[int]) -> str:
        """The words of ``ids`` up to ``<eos>``, without specials."""
        out = []
        for i in ids:
            if i == EOS:
                break
            if i >= len(SPECIALS):
                out.append(self.itos[i])
        return " ".join(out)
