"""The instructions ``pp-r2r eval --ids FILE`` scores: a subset of a split, named line by line.

The file holds one id per line: an instruction id (``<path_id>_<k>``, scores that instruction)
or a path id (``<path_id>``, scores every instruction of that entry; for NDH the ``inst_idx``).
Surrounding spaces are ignored, and so are blank lines and lines that start with ``#``
(comments). Every other line either matches an id of the split or is counted as unmatched and
reported (the first few of them by line number): nothing is dropped without a word.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Iterable, Sequence

from pp_r2r.errors import EvalError, InputError
from pp_r2r.io.files import LIMITS, open_user_file, text_lines
from pp_r2r.io.names import printable

__all__ = ["IdLines", "Subset", "read_ids", "match_ids"]

SHOWN = 5
"""How many unmatched lines a subset names."""


@dataclass(frozen=True)
class IdLines:
    """The ids of an ``--ids`` file: ``(line number, id)`` pairs, comments left out."""

    source: str
    ids: tuple[tuple[int, str], ...]


@dataclass(frozen=True)
class Subset:
    """The instructions an :class:`IdLines` chose from a split, and what it did not match."""

    source: str
    lines: int
    matched: int
    unmatched: tuple[tuple[int, str], ...]
    chosen: frozenset[str]

    def as_dict(self, predictions_not_scored: int = 0) -> dict:
        """The ``subset`` field of a summary."""
        return {"file": self.source, "ids": self.lines, "matched": self.matched,
                "unmatched": len(self.unmatched),
                "unmatched_lines": [{"line": n, "id": i} for n, i in self.unmatched[:SHOWN]],
                "instructions": len(self.chosen),
                "predictions_not_scored": predictions_not_scored}


def parse_ids(lines: Iterable[str], source: str) -> IdLines:
    """The ids of ``lines`` (see the module's docstring).

    >>> parse_ids(["# val_seen, long paths", "", " 7_0 ", "12"], "ids.txt").ids
    ((3, '7_0'), (4, '12'))
    """
    out = []
    for n, raw in enumerate(lines, 1):
        text = raw.strip()
        if text and not text.startswith("#"):
            out.append((n, text))
    return IdLines(source, tuple(out))


def read_ids(ids: str | os.PathLike | Sequence[str]) -> IdLines:
    """The ids of a file (UTF-8 text), or of a list of ids given directly.

    Raises :class:`~pp_r2r.errors.InputError` for a file that cannot be read or holds no id.
    """
    if isinstance(ids, (str, os.PathLike)):
        source = os.fspath(ids)
        with open_user_file(source, "--ids file", LIMITS["ids"]) as (f, _):
            try:  # a regular file within its bound, read a bounded line at a time
                lines = [text for _, text in text_lines(f, source)]
            except OSError as err:
                raise InputError(f"{source}: cannot read the --ids file: {err}") from err
    else:
        source, lines = "<ids>", list(ids)
    parsed = parse_ids(lines, source)
    if not parsed.ids:
        raise InputError(f"{source}: no id in the --ids file (one instr_id or path_id a line; "
                         "blank lines and # comments are skipped)")
    return parsed


def match_ids(ids: IdLines, episodes: Sequence[tuple[str, Sequence[str]]], split: str
              ) -> Subset:
    """The instructions of ``episodes`` (``(path id, instruction ids)`` pairs) that ``ids``
    names; :class:`~pp_r2r.errors.EvalError` where it names none of them.

    >>> s = match_ids(parse_ids(["7", "9_1", "8_0"], "f"), [("7", ["7_0", "7_1"]),
    ...               ("9", ["9_0", "9_1"])], "val")
    >>> sorted(s.chosen), s.matched, s.unmatched
    (['7_0', '7_1', '9_1'], 2, ((3, '8_0'),))
    """
    by_path = {pid: tuple(iids) for pid, iids in episodes}
    instructions = {iid for iids in by_path.values() for iid in iids}
    chosen: set[str] = set()
    unmatched = []
    for n, text in ids.ids:
        if text in instructions:
            chosen.add(text)
        elif text in by_path:
            chosen.update(by_path[text])
        else:
            unmatched.append((n, text))
    if not chosen:
        shown = ", ".join(f"line {n}: {printable(t)}" for n, t in unmatched[:SHOWN])
        raise EvalError(f"{ids.source}: none of its {len(ids.ids)} ids is an instr_id or "
                        f"path_id of split {split} ({shown})")
    return Subset(ids.source, len(ids.ids), len(ids.ids) - len(unmatched), tuple(unmatched),
                  frozenset(chosen))
