"""The ids of PP-R2R episodes and of their instructions.

A build gives every episode a new id, derived from the original entry's id and the deleted
step(s): injective, stable, disjoint from every input id (the manifest records the scheme as
``config.id_scheme``); R2R loaders name each instruction ``f"{path_id}_{k}"``.
"""

import math
import re
from typing import List, Sequence, Tuple, Union

__all__ = [
    "ID_OFFSET",
    "ID_STRIDE",
    "ID_STRIDE_MULTI",
    "MAX_ORIGINAL_ID",
    "ID_SCHEME",
    "ID_SCHEME_MULTI",
    "id_scheme",
    "episode_id",
    "set_rank",
    "new_id",
    "instr_id",
    "instr_ids",
    "parse_instr_id",
    "check_version",
]

ID_OFFSET = 10**12
"""Every new integer id is at least this large, so it never equals an input id below it."""
ID_STRIDE = 1000
"""Steps per original path the id scheme can number (``t < ID_STRIDE``)."""
MAX_ORIGINAL_ID = 10**9
"""Integer input ids must lie in ``[0, MAX_ORIGINAL_ID)`` for the scheme to stay injective."""

ID_SCHEME = {
    "name": "offset-stride",
    "formula": f"{ID_OFFSET} + original_id * {ID_STRIDE} + step",
    "string_formula": "{original_id}-p{step}",
    "offset": ID_OFFSET,
    "stride": ID_STRIDE,
}

ID_STRIDE_MULTI = 10**6
"""Sets of steps per original path the scheme numbers with ``--deletions K >= 2``
(``set_rank(steps) < ID_STRIDE_MULTI``: any two steps up to step 1413, any three up to 181).
The largest id, about ``1.001e15``, is still exact as a JavaScript number (below ``2**53``)."""

ID_SCHEME_MULTI = {
    "name": "offset-stride-colex",
    "formula": f"{ID_OFFSET} + original_id * {ID_STRIDE_MULTI} + rank(steps)",
    "string_formula": "{original_id}-p{t_1}-{t_2}-...-{t_K}",
    "rank": "sum of C(t_i, i) over the deleted steps t_1 < ... < t_K (colexicographic rank; "
            "the step itself for one deletion)",
    "offset": ID_OFFSET,
    "stride": ID_STRIDE_MULTI,
}


def id_scheme(deletions: int = 1) -> dict:
    """The manifest's ``config.id_scheme`` for a build with ``deletions`` edges per episode."""
    return ID_SCHEME if deletions == 1 else ID_SCHEME_MULTI


def episode_id(original_path_id: int, step: int) -> int:
    """The integer id of the episode that deletes step ``step`` of path ``original_path_id``.

    ``ID_OFFSET + original_path_id * ID_STRIDE + step``: injective, stable, and readable (the
    last three digits are the step, the digits before them after the leading ``1`` the original
    id). It is disjoint from every original id below ``ID_OFFSET``.

    >>> episode_id(5593, 2)
    1000005593002
    >>> divmod(episode_id(5593, 2) - ID_OFFSET, ID_STRIDE)
    (5593, 2)
    """
    if not 0 <= original_path_id < MAX_ORIGINAL_ID:
        raise ValueError(f"path_id {original_path_id} is outside [0, {MAX_ORIGINAL_ID})")
    if not 0 <= step < ID_STRIDE:
        raise ValueError(f"step {step} is outside [0, {ID_STRIDE})")
    return ID_OFFSET + original_path_id * ID_STRIDE + step


def set_rank(steps: Sequence[int]) -> int:
    """The colexicographic rank of a set of steps: ``sum(C(t_i, i))`` over ``t_1 < ... < t_K``.

    A bijection between the ``K``-sets of steps and ``0, 1, 2, ...`` that does not depend on
    the path's length; the rank of one step is the step itself.

    >>> set_rank([4]), set_rank([0, 1]), set_rank([0, 2]), set_rank([1, 2]), set_rank([0, 1, 2])
    (4, 0, 1, 2, 0)
    """
    return sum(_binomial(t, i) for i, t in enumerate(sorted(steps), 1))


def _binomial(n: int, k: int) -> int:
    """``C(n, k)``, 0 for ``k > n`` (as ``math.comb``, which Python 3.6 lacks).

    >>> [_binomial(5, k) for k in range(7)]
    [1, 5, 10, 10, 5, 1, 0]
    """
    if k > n:
        return 0
    out = 1
    for i in range(min(k, n - k)):
        out = out * (n - i) // (i + 1)
    return out


def new_id(original: Union[int, str], step: Union[int, Sequence[int]]) -> Union[int, str]:
    """The new id for an integer id (:func:`episode_id`) or a string id (``"{id}-p{step}"``).

    ``step`` is the deleted step, or the sorted deleted steps of a ``--deletions K`` episode:
    an integer id is then ``ID_OFFSET + original * ID_STRIDE_MULTI + set_rank(steps)`` (the
    last six digits number the set), a string id lists the steps.
    A string id keeps its underscores, so loaders that split ``instr_id`` on ``_`` still find
    the same number of parts.

    >>> new_id(12, 0), new_id("4774_17", 3), new_id(12, (1, 3)), new_id("4774_17", (1, 3))
    (1000000012000, '4774_17-p3', 1000012000004, '4774_17-p1-3')
    """
    if isinstance(step, int):
        return f"{original}-p{step}" if isinstance(original, str) else episode_id(original, step)
    if len(step) == 1:
        return new_id(original, step[0])
    if isinstance(original, str):
        return f"{original}-p" + "-".join(map(str, step))
    if not 0 <= original < MAX_ORIGINAL_ID:
        raise ValueError(f"path_id {original} is outside [0, {MAX_ORIGINAL_ID})")
    rank = set_rank(step)
    if rank >= ID_STRIDE_MULTI:
        raise ValueError(f"steps {list(step)} have rank {rank}, outside [0, {ID_STRIDE_MULTI})")
    return ID_OFFSET + original * ID_STRIDE_MULTI + rank


def instr_id(path_id: Union[int, str], k: int) -> str:
    """The id of instruction ``k`` of the entry ``path_id``, as R2R loaders build it.

    >>> instr_id(5593, 2), instr_id(1000005593002, 0)
    ('5593_2', '1000005593002_0')
    """
    return f"{path_id}_{k}"


def instr_ids(path_id: Union[int, str], num_instructions: int) -> List[str]:
    """The ids of every instruction of an entry (see :func:`instr_id`).

    >>> instr_ids(7, 3)
    ['7_0', '7_1', '7_2']
    """
    return [instr_id(path_id, k) for k in range(num_instructions)]


def parse_instr_id(value: str) -> Tuple[str, int]:
    """The entry id and instruction index of an instruction id: :func:`instr_id` read back.

    The id is split at its last underscore, so a string entry id may hold underscores of its
    own (``"4774_17-p3_1"``); the entry id comes back as text, as it stands in the instruction id.

    >>> parse_instr_id("5593_2"), parse_instr_id("4774_17-p3_1")
    (('5593', 2), ('4774_17-p3', 1))
    >>> parse_instr_id("5593")
    Traceback (most recent call last):
    ValueError: '5593' is not an instruction id PATHID_K
    """
    head, sep, k = value.rpartition("_") if isinstance(value, str) else ("", "", "")
    if not (sep and head and k.isdigit() and k.isascii()):
        raise ValueError(f"{value!r} is not an instruction id PATHID_K")
    return head, int(k)


_SEMVER = re.compile(r"\d+\.\d+\.\d+")


def check_version(version: str) -> str:
    """``version`` if it is a semantic version ``MAJOR.MINOR.PATCH``, else :class:`ValueError`.

    >>> check_version("1.2.0")
    '1.2.0'
    >>> check_version("1.2")
    Traceback (most recent call last):
    ValueError: '1.2' is not MAJOR.MINOR.PATCH, e.g. 1.0.0
    """
    if not isinstance(version, str) or not _SEMVER.fullmatch(version):
        raise ValueError(f"{version!r} is not MAJOR.MINOR.PATCH, e.g. 1.0.0")
    return version
