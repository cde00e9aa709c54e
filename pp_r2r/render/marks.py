"""What a panel says of an entry: its checked cuts, its title, the legend's words.

Every entry's perturbation is read through :func:`pp_r2r.core.entry.cuts_of`, whatever the
number of deletions ``K``: one deletion is the case ``K = 1``. Only the words differ where they
always did: a panel of one deletion says ``step t deleted`` and ``detour L m``, one of several
says the steps, ``K`` and the policy.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

from pp_r2r.core.entry import Cuts, cuts_of
from pp_r2r.core.graph import path_length, walk_problem
from pp_r2r.errors import InputError
from pp_r2r.io.schemas import first_problem

__all__ = ["Marked", "check_entry", "titles", "legend_labels"]


class Marked(NamedTuple):
    """An entry that :func:`check_entry` passed, with its cuts (``None``: plain R2R)."""

    entry: dict
    cuts: Cuts | None

    @property
    def original(self) -> list[str]:
        """The original path (the path itself for a plain R2R entry)."""
        return self.entry["path"] if self.cuts is None else self.entry["original_path"]


def _field(cuts: Cuts, one: str, several: str, i: int) -> str:
    """The name of a perturbation field: ``one`` for ``K = 1``, else ``several`` of index
    ``i``."""
    return f"perturbation.{one}" if cuts.k == 1 else f"perturbation.{several}".format(i)


def _walks(entry: dict, cuts: Cuts | None) -> list[tuple[str, list, bool]]:
    """``(field, viewpoints, whether a list)`` of every viewpoint the panel draws: each list a
    walk of the graph, each single field (a rejoin node) one of its viewpoints."""
    walks = [("path", entry["path"], True)]
    if cuts is None:
        return walks
    walks.append(("original_path", entry["original_path"], True))
    for i, d in enumerate(cuts.detours):
        walks.append((_field(cuts, "detour", "detours[{}].path", i), list(d.path), True))
        walks.append((_field(cuts, "rejoin_node", "detours[{}].rejoin_node", i),
                      [d.rejoin_node], False))
    for i, edge in enumerate(cuts.deleted_edges):
        walks.append((_field(cuts, "deleted_edge", "deleted_edges[{}]", i), list(edge), True))
    return walks


def check_entry(entry: dict, where: str, G) -> Marked:
    """``entry`` with its cuts, checked to be drawable on the scan graph ``G``.

    A PP-R2R entry must satisfy ``schemas/entry.schema.json``; a plain R2R entry (no
    ``perturbation``) needs a ``scan`` and a ``path``. Every path, detour and deleted edge must
    be a walk of ``G`` and every rejoin node a viewpoint of it.

    Raises :class:`~pp_r2r.errors.InputError` starting with ``where`` and naming the field.
    """
    if entry.get("perturbation") is None:
        _check_plain(entry, where)
        cuts = None
    else:
        problem = first_problem("entry", entry)
        if problem is not None:
            field = f"field '{problem.path}': " if problem.path else ""
            raise InputError(f"{where}: {field}{_short(problem.message)} (see "
                             "schemas/entry.schema.json; pp-r2r validate lists every problem)")
        cuts = cuts_of(entry["perturbation"])
    excluded = G.graph.get("excluded", ())
    for name, nodes, is_list in _walks(entry, cuts):
        bad = walk_problem(G, nodes, entry["scan"], excluded)
        if bad is not None:
            k, why = bad
            at = f"{name}[{k}]" if is_list else name
            raise InputError(f"{where}: field '{at}': {why} - pass the --connectivity folder "
                             "the dataset was built from")
    return Marked(entry, cuts)


def _check_plain(entry: dict, where: str) -> None:
    if not isinstance(entry.get("scan"), str):
        raise InputError(f"{where}: field 'scan' is missing or not a string")
    path = entry.get("path")
    if not (isinstance(path, list) and path and all(isinstance(v, str) for v in path)):
        raise InputError(f"{where}: field 'path' is missing or not a list of viewpoint ids")


def _short(text: str, limit: int = 200) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _length(G, path: Sequence[str]) -> float:
    return path_length(lambda a, b: G[a][b]["weight"], path)


def _number(value, fallback: float) -> float:
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        return float(value)
    return fallback


def titles(split: str, marked: Sequence[Marked], G, id_field: str) -> tuple[str, list[str]]:
    """``(the figure's title, each panel's title)``."""
    first, cuts = marked[0]
    scan = first["scan"]
    if cuts is None:
        head = f"scan {scan} · split {split}"
    else:
        orig = first["original_path"]
        oid = first.get(f"original_{id_field}", first.get("original_path_id"))
        head = (
            f"scan {scan} · split {split} · original path {oid}: "
            f"{len(orig)} viewpoints, {first['original_distance']:.2f} m"
        )
    return head, [_panel_title(m, G, id_field) for m in marked]


def _panel_title(m: Marked, G, id_field: str) -> str:
    e, cuts = m
    if cuts is None:
        plen = _number(e.get("distance"), _length(G, e["path"]))
        return (f"{id_field} {e.get(id_field)}: {len(e['path'])} viewpoints, {plen:.2f} m "
                "(R2R, no perturbation)")
    plen = float(e["distance"])
    n = len(cuts.detours)
    if cuts.k == 1:
        (t,), (d,) = cuts.steps, cuts.detours
        # the paper's rejoin goes unsaid, as before policies existed
        what = f"step {t} deleted (viewpoints {t}-{t + 1})" + (
            f" · policy {cuts.policy}" if cuts.policy != "rejoin" else "")
        detours = f"detour {d.length:.2f} m, rejoins at viewpoint {d.rejoin_index}"
    else:
        steps = ", ".join(str(t) for t in cuts.steps)
        cut = ", ".join(f"{t}-{t + 1}" for t in cuts.steps)
        what = f"steps {steps} deleted (viewpoints {cut}) · K = {cuts.k}, policy {cuts.policy}"
        lengths = ", ".join(f"{d.length:.2f} m" for d in cuts.detours)
        rejoins = ", ".join(str(d.rejoin_index) for d in cuts.detours)
        s = "s" if n != 1 else ""
        detours = f"{n} detour{s} ({lengths}), rejoining at viewpoint{s} {rejoins}"
    return (f"{id_field} {e.get(id_field)}: {what}\n"
            f"perturbation-aware path: {len(e['path'])} viewpoints, {plen:.2f} m "
            f"({plen - e['original_distance']:+.2f} m)\n{detours}")


def legend_labels(marked: Sequence[Marked]) -> dict:
    """The legend's labels of the deleted edges, detours and rejoin nodes: as for one deletion
    unless a panel has several deleted edges; then they say ``K`` and the policy."""
    cuts = [m.cuts for m in marked if m.cuts is not None]
    if all(c.k == 1 for c in cuts):
        return {}
    ks = ", ".join(str(k) for k in sorted({c.k for c in cuts}))
    policies = ", ".join(sorted({c.policy for c in cuts}))
    return {"deleted": f"deleted edges (K = {ks})", "detour": f"detours (policy {policies})",
            "rejoin": "rejoin nodes"}
