"""The instruction tokenizer and a vocabulary built from the training instructions (no torch).

Pinned choices
--------------
* **Tokens** are the lowercase runs of letters and digits, and the punctuation marks
  ``. , ! ? ; :`` as tokens of their own (they separate sub-instructions); everything else is a
  separator. ``"Turn left, then stop."`` is ``turn left , then stop .``.
* **Vocabulary**: ``<pad>`` (id 0) and ``<unk>`` (id 1), then every token seen at least
  ``min_count`` times in the training instructions, by decreasing count and then alphabetically,
  so the same instructions always give the same ids.
* **Length**: an instruction is cut to its first ``max_length`` tokens (80, as EnvDrop).
"""

from __future__ import annotations

import re
from collections import Counter
from pathlib import Path
from typing import Iterable, Sequence

import orjson

from pp_r2r.errors import InputError
from pp_r2r.io.files import LIMITS, read_user_bytes
from pp_r2r.io.jsonio import dumps_meta

__all__ = ["PAD", "UNK", "MAX_LENGTH", "tokenize", "Vocab"]

PAD, UNK = "<pad>", "<unk>"
MAX_LENGTH = 80
_TOKEN = re.compile(r"[a-z0-9]+|[.,!?;:]")


def tokenize(text: str) -> list[str]:
    """The tokens of an instruction.

    >>> tokenize("Walk past the sofa, then STOP at door #3.")
    ['walk', 'past', 'the', 'sofa', ',', 'then', 'stop', 'at', 'door', '3', '.']
    """
    return _TOKEN.findall(text.lower())


class Vocab:
    """Token <-> id, with ``<pad>`` = 0 and ``<unk>`` = 1.

    >>> v = Vocab.build(["go left", "go right", "go left ."], min_count=2)
    >>> v.itos, v.encode("Go LEFT now")
    (['<pad>', '<unk>', 'go', 'left'], [2, 3, 1])
    """

    def __init__(self, itos: Sequence[str], min_count: int = 1, max_length: int = MAX_LENGTH):
        if list(itos[:2]) != [PAD, UNK]:
            raise ValueError(f"a vocabulary starts with {PAD}, {UNK}")
        self.itos = list(itos)
        self.stoi = {w: i for i, w in enumerate(self.itos)}
        if len(self.stoi) != len(self.itos):
            raise ValueError("a vocabulary lists each token once")
        self.min_count = min_count
        self.max_length = max_length

    @classmethod
    def build(
        cls, instructions: Iterable[str], min_count: int = 5, max_length: int = MAX_LENGTH
    ) -> Vocab:
        """The vocabulary of ``instructions`` (see the module's pinned choices)."""
        counts = Counter(t for text in instructions for t in tokenize(text))
        words = sorted((w for w, c in counts.items() if c >= min_count),
                       key=lambda w: (-counts[w], w))
        return cls([PAD, UNK, *words], min_count, max_length)

    def __len__(self) -> int:
        return len(self.itos)

    def encode(self, text: str) -> list[int]:
        """Token ids of ``text``, cut to :attr:`max_length`; at least one id (``<unk>`` for an
        empty instruction, so that the encoder always has a step)."""
        ids = [self.stoi.get(t, 1) for t in tokenize(text)[: self.max_length]]
        return ids or [1]

    def to_json(self) -> dict:
        return {"itos": self.itos, "min_count": self.min_count, "max_length": self.max_length,
                "tokenizer": _TOKEN.pattern, "lowercase": True}

    def save(self, path: str | Path) -> None:
        Path(path).write_bytes(dumps_meta(self.to_json()))

    @classmethod
    def load(cls, path: str | Path) -> Vocab:
        raw = read_user_bytes(path, "vocabulary", LIMITS["config"])  # a regular file only
        try:
            data = orjson.loads(raw)
            return cls(data["itos"], data["min_count"], data["max_length"])
        except (orjson.JSONDecodeError, KeyError, TypeError, ValueError) as err:
            raise InputError(f"{path}: not a vocabulary written by pp-r2r train: {err}") from err
