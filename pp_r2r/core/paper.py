"""The PP-R2R statistics the PROPER paper publishes (Tables 1-3), as printed.

Each value is kept as the text the paper prints (without thousands separators and ``%``), so
that its precision is known: ``"6.0"`` is given to 0.1 m or step, ``"12.72"`` is a percentage
to 0.01, ``"4675"`` is a count. Split names are those of the R2R files (``train``,
``val_seen``, ``val_unseen``), not the paper's headings. ``metric`` is the dotted key of the
value in a split's section of :func:`pp_r2r.stats.dataset_stats` (``table1``, ``table2``,
``table3``).

The minimum, maximum and mean number of deletable steps (1, 6 and 4) are printed once for the
whole of PP-R2R (Section D.1); they are listed here for each split, which is how the data is
compared with them.

Table 3's shares are not counts of Table 1's perturbable paths: no ``k`` gives ``100 k / 335``
or ``100 k / 769`` equal to the published val_seen and val_unseen figures (84.73 is between
283/335 = 84.48 and 284/335 = 84.78). :data:`TABLE3_DENOMINATORS` are denominators that do.

References
----------
.. [1] "Towards Deviation-Robust Agent Navigation via Perturbation-Aware Contrastive Learning"
   (PROPER), Section D.1, Tables 1-3.
"""

from typing import NamedTuple, Tuple, Union

__all__ = ["Published", "PUBLISHED", "PAPER_SPLITS", "TABLE3_DENOMINATORS"]


class Published(NamedTuple):
    """One published cell."""

    table: str
    """``"1"``, ``"2"`` or ``"3"``."""
    split: str
    metric: str
    """Dotted key into the split's ``table{N}`` section, e.g. ``"r2r.steps.mean"``."""
    text: str
    """The value as printed, e.g. ``"9.9"``."""

    @property
    def decimals(self) -> int:
        """Digits after the decimal point of the printed value.

        >>> Published("1", "train", "r2r.distance.mean", "9.9").decimals
        1
        """
        return len(self.text.partition(".")[2])

    @property
    def value(self) -> Union[int, float]:
        """The printed value as a number (an ``int`` when printed without decimals).

        >>> Published("2", "train", "bins.1-2.pct", "12.72").value
        12.72
        """
        return float(self.text) if self.decimals else int(self.text)


PAPER_SPLITS = ("train", "val_seen", "val_unseen")

_TABLE1 = {  # R2R paths, steps, distance (m); PP-R2R paths, steps, distance (m)
    "train": ("4675", "6.0", "9.9", "4623", "7.8", "13.3"),
    "val_seen": ("340", "6.1", "10.2", "335", "7.9", "14.6"),
    "val_unseen": ("783", "6.0", "9.5", "769", "9.0", "15.9"),
}
_TABLE1_METRICS = (
    "r2r.trajectories", "r2r.steps.mean", "r2r.distance.mean",
    "pp_r2r.trajectories", "pp_r2r.steps.mean", "pp_r2r.distance.mean",
)
_TABLE2_RANGE = ("1", "6", "4")  # min, max, mean deletable steps, for PP-R2R as a whole
_TABLE2 = {  # % of perturbable paths with 1-2 / 3-4 / 5+ deletable steps
    "train": ("12.72", "51.31", "35.97"),
    "val_seen": ("11.94", "48.06", "40.00"),
    "val_unseen": ("14.43", "54.10", "31.47"),
}
_TABLE3 = {  # % of perturbable paths with a deletable step in the beginning / middle / end
    "train": ("85.59", "83.13", "91.97"),
    "val_seen": ("84.73", "81.44", "94.90"),
    "val_unseen": ("84.90", "81.25", "89.46"),
}


def _published() -> Tuple[Published, ...]:
    cells = []
    for split in PAPER_SPLITS:
        cells += [Published("1", split, m, v) for m, v in zip(_TABLE1_METRICS, _TABLE1[split])]
    for split in PAPER_SPLITS:
        cells += [
            Published("2", split, f"deletable_steps.{m}", v)
            for m, v in zip(("min", "max", "mean"), _TABLE2_RANGE)
        ]
        cells += [
            Published("2", split, f"bins.{b}.pct", v)
            for b, v in zip(("1-2", "3-4", "5+"), _TABLE2[split])
        ]
    for split in PAPER_SPLITS:
        cells += [
            Published("3", split, f"{p}.pct", v)
            for p, v in zip(("beginning", "middle", "end"), _TABLE3[split])
        ]
    return tuple(cells)


PUBLISHED: Tuple[Published, ...] = _published()
"""Every published cell of Tables 1-3, table by table, split by split."""

TABLE3_DENOMINATORS = {"train": 4623, "val_seen": 334, "val_unseen": 768}
"""Denominators the published Table 3 needs: train's perturbable paths (Table 1's 4,623) and
val_seen's and val_unseen's less one (335 - 1, 769 - 1). With them, counts of the partition
:data:`pp_r2r.stats.definitions.FOUND_PARTITION` give 7 of the 9 published figures exactly and
the other two to 0.01 (docs/stats.md); nothing in the paper names them."""
