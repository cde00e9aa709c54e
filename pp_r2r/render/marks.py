"""What a panel says of an entry: its checked cuts, its title, the legend's words.

Every entry's perturbation is read through :func:`pp_r2r.core.entry.cuts_of`, whatever the
number of deletions ``K``: one deletion is the case ``K = 1``. Only the words differ where they
always did: a panel of one deletion says ``step t deleted`` and ``detour L m``, one of several
says the steps, ``K`` and the policy.

An NDH entry (CVDN's, PP-NDH or plain: :mod:`pp_r2r.core.ndh`) is drawn in R2R's shape
(:func:`~pp_r2r.core.ndh.as_r2r`): its path is the chosen field's (a PP-NDH episode's cut field),
its original path ``original_<field>``, and its goal region ``end_panos`` is marked; the words
name the field instead of ``path``.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

from pp_r2r.core.entry import cuts_of
from pp_r2r.core.records import EntryPerturbation
from pp_r2r.core.graph import path_length, walk_problem
from pp_r2r.core.ndh import (DEFAULT_PATH_FIELD, PATH_FIELDS, as_r2r, cut_field, is_ndh,
                             trusted_field)
from pp_r2r.errors import InputError
from pp_r2r.io.schemas import first_problem

__all__ = ["Marked", "check_entry", "titles", "legend_labels"]


class Marked(NamedTuple):
    """An entry that :func:`check_entry` passed, with its cuts (``None``: plain R2R or NDH).

    ``entry`` is in R2R's shape (an NDH entry through :func:`~pp_r2r.core.ndh.as_r2r`);
    ``field`` names the entry's field that holds ``entry["path"]`` (``path``, or NDH's cut or
    chosen field) and ``region`` is an NDH entry's goal region (``end_panos``).
    """

    entry: dict
    cuts: EntryPerturbation | None
    field: str = "path"
    region: tuple[str, ...] = ()

    @property
    def ndh(self) -> bool:
        return self.field != "path"

    @property
    def original(self) -> list[str]:
        """The original path (the path itself for a plain R2R entry)."""
        return self.entry["path"] if self.cuts is None else self.entry["original_path"]


def _field(cuts: EntryPerturbation, one: str, several: str, i: int) -> str:
    """The name of a perturbation field: ``one`` for ``K = 1``, else ``several`` of index
    ``i``."""
    return f"perturbation.{one}" if cuts.k == 1 else f"perturbation.{several}".format(i)


def _walks(entry: dict, cuts: EntryPerturbation | None, field: str = "path",
           region: Sequence[str] = ()) -> list[tuple[str, list, bool]]:
    """``(field, viewpoints, whether a list)`` of every viewpoint the panel draws: each list a
    walk of the graph, each single field (a rejoin node, a viewpoint of the goal region) one of
    its viewpoints. ``field`` names the entry's path (NDH's chosen field)."""
    walks = [(field, entry["path"], True)]
    walks += [(f"end_panos[{i}]", [v], False) for i, v in enumerate(region)]
    if cuts is None:
        return walks
    walks.append((f"original_{field}", entry["original_path"], True))
    for i, d in enumerate(cuts.detours):
        walks.append((_field(cuts, "detour", "detours[{}].path", i), list(d.path), True))
        walks.append((_field(cuts, "rejoin_node", "detours[{}].rejoin_node", i),
                      [d.rejoin_node], False))
    for i, edge in enumerate(cuts.deleted_edges):
        walks.append((_field(cuts, "deleted_edge", "deleted_edges[{}]", i), list(edge), True))
    return walks


def check_entry(entry: dict, where: str, G, path_field: str = DEFAULT_PATH_FIELD) -> Marked:
    """``entry`` with its cuts, checked to be drawable on the scan graph ``G``.

    A PP-R2R or PP-NDH entry must satisfy ``schemas/entry.schema.json``; a plain R2R entry (no
    ``perturbation``) needs a ``scan`` and a ``path``, a plain NDH entry a ``scan`` and the path
    ``path_field`` chooses (:func:`pp_r2r.core.ndh.resolve_field`; a PP-NDH episode's is its cut
    field). Every path, detour and deleted edge must be a walk of ``G`` and every rejoin node
    and every viewpoint of an NDH goal region (``end_panos``) a viewpoint of it.

    Raises :class:`~pp_r2r.errors.InputError` starting with ``where`` and naming the field.
    """
    field, region = "path", ()
    if is_ndh(entry):
        field, region = _check_ndh(entry, where, path_field)
        entry = as_r2r(entry, field)
    if entry.get("perturbation") is None:
        _check_plain(entry, where, field)
        cuts = None
    else:
        problem = first_problem("entry", entry)
        if problem is not None:
            field = f"field '{problem.path}': " if problem.path else ""
            raise InputError(f"{where}: {field}{_short(problem.message)} (see "
                             "schemas/entry.schema.json; pp-r2r validate lists every problem)")
        cuts = cuts_of(entry["perturbation"])
    excluded = G.graph.get("excluded", ())
    for name, nodes, is_list in _walks(entry, cuts, field, region):
        bad = walk_problem(G, nodes, entry["scan"], excluded)
        if bad is not None:
            k, why = bad
            at = f"{name}[{k}]" if is_list else name
            raise InputError(f"{where}: field '{at}': {why} - pass the --connectivity folder "
                             "the dataset was built from")
    return Marked(entry, cuts, field, region)


def _viewpoints(value) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, str) for v in value)


def _check_plain(entry: dict, where: str, field: str = "path") -> None:
    if not isinstance(entry.get("scan"), str):
        raise InputError(f"{where}: field 'scan' is missing or not a string")
    if not _viewpoints(entry.get("path")):
        raise InputError(f"{where}: field '{field}' is missing or not a list of viewpoint ids")


def _check_ndh(entry: dict, where: str, path_field: str) -> tuple[str, tuple[str, ...]]:
    """``(the field drawn, the goal region)`` of an NDH entry: a PP-NDH episode's cut field,
    else the one ``path_field`` chooses (for ``trusted_path``, both paths must be readable)."""
    if path_field not in PATH_FIELDS:
        raise ValueError(f"path_field must be one of {PATH_FIELDS}, not {path_field!r}")
    field = cut_field(entry)
    if field is None and path_field == "trusted_path":
        for f in PATH_FIELDS[:2]:
            if not _viewpoints(entry.get(f)):
                raise InputError(f"{where}: field '{f}' is missing or not a list of viewpoint "
                                 "ids (trusted_path reads both paths)")
        field = trusted_field(entry)
    field = field or path_field
    if not _viewpoints(entry.get(field)):
        raise InputError(f"{where}: field '{field}' is missing or not a list of viewpoint ids")
    region = entry.get("end_panos", [])
    if not (isinstance(region, list) and all(isinstance(v, str) for v in region)):
        raise InputError(f"{where}: field 'end_panos' is not a list of viewpoint ids")
    return field, tuple(dict.fromkeys(region))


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
    first, cuts = marked[0].entry, marked[0].cuts
    scan = first["scan"]
    if cuts is None:
        head = f"scan {scan} · split {split}"
    else:
        orig = first["original_path"]
        oid = first.get(f"original_{id_field}", first.get("original_path_id"))
        what = (f"original {marked[0].field} of {id_field} {oid}" if marked[0].ndh
                else f"original path {oid}")
        head = (
            f"scan {scan} · split {split} · {what}: "
            f"{len(orig)} viewpoints, {first['original_distance']:.2f} m"
        )
    return head, [_panel_title(m, G, id_field) for m in marked]


def _region_line(m: Marked) -> str:
    """An NDH panel's last line: the goal region, and whether the path ends in it."""
    n = len(m.region)
    inside = "inside" if m.entry["path"][-1] in m.region else "outside"
    return (f"\ngoal region (end_panos): {n} viewpoint{'s' if n != 1 else ''}, "
            f"{m.field} ends {inside} it") if m.ndh else ""


def _panel_title(m: Marked, G, id_field: str) -> str:
    e, cuts = m.entry, m.cuts
    if cuts is None:
        plen = _number(e.get("distance"), _length(G, e["path"]))
        form = f"NDH {m.field}" if m.ndh else "R2R"
        return (f"{id_field} {e.get(id_field)}: {len(e['path'])} viewpoints, {plen:.2f} m "
                f"({form}, no perturbation){_region_line(m)}")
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
            f"perturbation-aware {'path' if m.field == 'path' else m.field}: "
            f"{len(e['path'])} viewpoints, {plen:.2f} m "
            f"({plen - e['original_distance']:+.2f} m)\n{detours}{_region_line(m)}")


def legend_labels(marked: Sequence[Marked]) -> dict:
    """The legend's labels of the deleted edges, detours and rejoin nodes: as for one deletion
    unless a panel has several deleted edges; then they say ``K`` and the policy. For NDH
    entries the original path and the goal are named by the field drawn."""
    cuts = [m.cuts for m in marked if m.cuts is not None]
    words = {}
    if marked and marked[0].ndh:
        field = marked[0].field
        words = {"path": f"original {field} (0 = start)", "goal": f"end of {field}"}
    if all(c.k == 1 for c in cuts):
        return words
    ks = ", ".join(str(k) for k in sorted({c.k for c in cuts}))
    policies = ", ".join(sorted({c.policy for c in cuts}))
    return words | {"deleted": f"deleted edges (K = {ks})",
                    "detour": f"detours (policy {policies})", "rejoin": "rejoin nodes"}
