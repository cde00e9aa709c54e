"""The instruction-level items PROPER trains on (no torch; Python 3.6+).

An **item** is one instruction of one episode: ``instr_id`` ``"{path_id}_{k}"``, as the R2R
loaders of EnvDrop, Recurrent-VLN-BERT and HAMT number them. Its ``group`` is the *original*
R2R path id (the path id itself for an R2R entry): items of one group are perturbations of one
trajectory, which the contrastive losses treat as intra-, never inter-negatives.
"""

from typing import Any, List, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

from pp_r2r.core.ids import parse_instr_id
from pp_r2r.errors import InputError

__all__ = ["Item", "make_items", "item_from_instruction", "r2r_item"]

Step = Union[int, Tuple[int, ...], None]


class Item(NamedTuple):
    """One instruction of an R2R (per-free) or PP-R2R (per-based) entry."""

    instr_id: str
    entry: Mapping
    """The episode: an R2R entry, or a PP-R2R entry (with ``perturbation``)."""
    instruction: str
    group: int
    """The original R2R path id."""
    step: Step = None
    """The deleted step of a per-based item (for an entry with several deleted edges, from a
    ``pp-r2r build --deletions K`` with ``K >= 2``, the tuple of its deleted steps), ``None``
    for a per-free one."""

    @property
    def perturbed(self) -> bool:
        return self.step is not None

    @property
    def steps(self) -> Tuple[int, ...]:
        """Every deleted step, in path order (``()`` for a per-free item).

        >>> Item("1_0", {}, "go", 1).steps, Item("5_0", {}, "go", 1, 2).steps
        ((), (2,))
        >>> Item("7_0", {}, "go", 1, (0, 2)).steps
        (0, 2)
        """
        if self.step is None:
            return ()
        return self.step if isinstance(self.step, tuple) else (self.step,)

    @property
    def index(self) -> int:
        """``k``, the instruction's index in its entry (the last part of ``instr_id``)."""
        return parse_instr_id(self.instr_id)[1]

    @property
    def key(self) -> Tuple[int, int, Step]:
        """``(original path id, instruction index, step)``: what identifies an item.

        >>> Item("1000000005002_1", {}, "go", 5, 2).key
        (5, 1, 2)
        """
        return self.group, self.index, self.step

    def as_instruction(self) -> dict:
        """The item as the R2R loaders of the agent codebases hold one instruction: the entry's
        fields, ``instr_id``, and ``instructions`` the one instruction's text.

        >>> Item("7_1", {"path_id": 7, "instructions": ["a", "b"]}, "b", 7).as_instruction()
        {'path_id': 7, 'instructions': 'b', 'instr_id': '7_1'}
        """
        out = dict(self.entry)
        out["instructions"] = self.instruction
        out["instr_id"] = self.instr_id
        return out


def _step_of(perturbation: Optional[Mapping]) -> Step:
    if perturbation is None:
        return None
    if "step" in perturbation:
        return int(perturbation["step"])
    return tuple(int(s) for s in perturbation["steps"])


def make_items(entries: Sequence[Mapping], where: str = "<entries>") -> List[Item]:
    """One :class:`Item` per instruction of each entry, in entry order.

    A PP-R2R entry's ``perturbation`` may have either form of :mod:`pp_r2r.core.entry`: the
    singular one (``step``) gives the item that step, the plural one (``steps``, several
    deleted edges) the tuple of its steps.

    Raises
    ------
    InputError
        An entry without ``path_id`` / ``instructions`` (or a per-based one without
        ``original_path_id``), naming ``where``, the entry and the field.
    """
    out = []
    for i, e in enumerate(entries):
        try:
            pid = e["path_id"]
            p = e.get("perturbation")
            group = e["original_path_id"] if p is not None else pid
            step = _step_of(p)
            for k, text in enumerate(e["instructions"]):
                out.append(Item("{}_{}".format(pid, k), e, text, int(group), step))
        except (KeyError, TypeError, ValueError) as err:
            raise InputError(
                "{}: entry {}: missing or malformed field {}".format(where, i, err)) from err
    return out


def item_from_instruction(instruction: Mapping[str, Any]) -> Item:
    """The :class:`Item` of one instruction as an agent codebase's R2R loader holds it (a dict
    with ``instr_id``, ``instructions`` the text, and the entry's fields: ``scan``, ``path``,
    ``path_id``, and for a PP-R2R one ``perturbation`` and ``original_path_id``).

    >>> it = item_from_instruction({"instr_id": "7_1", "path_id": 7, "instructions": "b"})
    >>> it.group, it.index, it.step, it.instruction
    (7, 1, None, 'b')
    """
    p = instruction.get("perturbation")
    group = instruction["original_path_id"] if p is not None else instruction["path_id"]
    entry = {k: v for k, v in instruction.items() if k != "instr_id"}
    return Item(str(instruction["instr_id"]), entry, str(instruction["instructions"]),
                int(group), _step_of(p))


_ORIGINAL_FIELDS = ("perturbation", "original_path", "original_path_id", "original_distance")


def r2r_item(item: Item) -> Item:
    """The R2R item a perturbed item was made from (the item itself if per-free)."""
    if not item.perturbed:
        return item
    e = {k: v for k, v in item.entry.items() if k not in _ORIGINAL_FIELDS}
    e.update(path=item.entry["original_path"], path_id=item.entry["original_path_id"],
             distance=item.entry.get("original_distance"))
    return Item("{}_{}".format(e["path_id"], item.index), e, item.instruction, item.group)
