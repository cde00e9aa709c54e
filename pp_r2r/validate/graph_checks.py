"""The checks of an entry on its scan's graph (scope ``entry``, with ``--connectivity``), and the
radius rule, which the graph checks more fully.

Everything here is recomputed independently of the build, on the scan's graph
(:class:`pp_r2r.validate.graphs.ScanTools`, networkx's searches): walks and lengths, the
detours' lengths, the shortest distances without the deleted edges (Dijkstra), and whether the
goal stays reachable from every cut point.
"""

from __future__ import annotations

import math

from pp_r2r.core.search import LENGTH_TOL
from pp_r2r.validate.entries import EntrySubject
from pp_r2r.validate.registry import check
from pp_r2r.validate.report import LENGTH_TOLERANCE
from pp_r2r.io.names import is_id
from pp_r2r.validate.state import UNKNOWN, fmt

__all__: list[str] = []

_S = ("schema",)


@check("entry", "walk", requires=_S, graph=True)
def walk(s: EntrySubject) -> None:
    """The path, each detour and the original path are walks on the scan's graph."""
    g = s.graph
    bad = g.walk_problem(s.path)
    if bad is None and "composition" not in s.failed and is_checked_with_table(
        s, s.e.get(s.run.original_key)
    ):
        return  # the common case: each detour a stretch of the path, the original the table's
    walks = {"path": bad}
    if bad is not None or "composition" in s.failed:
        # else each detour is a stretch of the path (composition), so a walk with it
        walks.update((f"perturbation.{s.form.detour_path(j)}",
                      g.walk_problem(d.path))
                     for j, d in enumerate(s.cuts.detours))
    if not is_checked_with_table(s, s.e.get(s.run.original_key)):
        walks["original_path"] = g.walk_problem(s.orig)
    for name, bad in walks.items():
        if bad is not None:
            s.add("walk", f"{name}[{bad[0]}]: {bad[1]}", f"{name}[{bad[0]}]")


def is_checked_with_table(s: EntrySubject, oid) -> bool:
    """Whether the original path is the table's path of ``oid`` (checked there)."""
    return is_id(oid) and s.orig == s.sp.table_path(oid)


@check("entry", "deleted_edge_not_in_graph", requires=_S, graph=True)
def in_graph(s: EntrySubject) -> None:
    """Each deleted edge is an edge of the scan's graph."""
    for q, (a, b) in enumerate(s.cuts.deleted_edges):
        if not s.graph.G.has_edge(a, b):
            s.add("deleted_edge_not_in_graph", f"({a}, {b}) is not an edge of scan "
                  f"{s.e['scan']}", s.field(s.form.edge(q)))


@check("entry", "distance", requires=(*_S, "walk"), graph=True)
def distance(s: EntrySubject) -> None:
    """distance is the length of the path."""
    length = s.graph.length(s.path)
    if abs(s.e["distance"] - length) > LENGTH_TOLERANCE:
        s.add("distance", f"distance is {fmt(s.e['distance'])}, but the path is {fmt(length)} m "
              "long", "distance")


@check("entry", "detour_length", requires=(*_S, "walk"), graph=True)
def detour_length(s: EntrySubject) -> None:
    """Each detour's length is that of its path."""
    s.detour_lengths = []
    for j, d in enumerate(s.cuts.detours):
        length = s.graph.length(d.path)
        s.detour_lengths.append(length)
        if abs(d.length - length) > LENGTH_TOLERANCE:
            name = s.form.detour_length(j)
            s.add("detour_length", f"{name} is {fmt(d.length)}, but the detour is {fmt(length)} "
                  "m long", s.field(name))


@check("entry", "reachability",
       requires=(*_S, "deleted_edge_not_on_path", "deleted_edge_not_in_graph"), graph=True)
def cut_points(s: EntrySubject) -> None:
    """Without the deleted edges the goal stays reachable from every cut point."""
    orig = s.orig
    bad = s.graph.cut_off(orig, s.steps)
    if bad is not None:
        edges = f"the {s.cuts.k} deleted edges" if s.form.plural else "the deleted edge"
        s.add("reachability", f"without {edges} the goal {orig[-1]} cannot be reached from "
              f"original_path[{bad}] {orig[bad]}, the cut point of step {bad}",
              s.field(s.form.steps))


@check("entry", ("detour_not_shortest", "rejoin_not_nearest"),
       requires=(*_S, "walk", "deleted_edge_not_in_graph", "deleted_edge_not_on_path",
                 "composition"), graph=True)
def shortest(s: EntrySubject) -> None:
    """Eq. 2-3: each detour is a shortest path from its step's near end to its rejoin node,
    and the rejoin node the ground-truth policy's (for rejoin the nearest), in the graph
    without the deleted edges."""
    orig, cut = s.orig, s.cut
    for j, d in enumerate(s.cuts.detours):
        own = {(orig[d.step], orig[d.step + 1]), (orig[d.step + 1], orig[d.step])}
        along = [(a, b) for a, b in zip(d.path, d.path[1:]) if (a, b) in cut]
        if any(x in own for x in along):
            continue  # no detour at all: uses_deleted_edge says so
        dist, cutoff = _detour_shortest(s, j, d, along[0] if along else None)
        _rejoin_nearest(s, j, d, dist, cutoff)


def _detour_shortest(s: EntrySubject, j: int, d, crossing) -> tuple[dict, float]:
    """``detour_not_shortest`` for detour ``j``; the distances from its start without the
    deleted edges, to every node within the returned cutoff (nearer than the detour's end, or
    all with a ``crossing``: a deleted edge it walks along)."""
    g, u, target, dlength = s.graph, s.orig[d.step], s.orig[d.rejoin_index], s.detour_lengths[j]
    cutoff = None if crossing else dlength + LENGTH_TOLERANCE
    dist = g.distances(u, s.cut_edges, cutoff)
    field = s.field(s.form.detour_path(j))
    if crossing is not None:
        if target in dist:
            best = g.shortest_path(u, target, s.cut_edges)
            shortest = f"the shortest is {' -> '.join(best)}, {fmt(dist[target])} m"
        else:
            shortest = f"{target} cannot be reached from {u} at all"
        s.add("detour_not_shortest", f"the detour from {u} to {target} walks along the deleted "
              f"edge ({crossing[0]}, {crossing[1]}), so it is no path {s.form.without}: "
              f"{shortest}", field)
    elif dlength > dist[target] + LENGTH_TOLERANCE:
        best = g.shortest_path(u, target, s.cut_edges)
        s.add("detour_not_shortest", f"the detour from {u} to {target} is {fmt(dlength)} m, but "
              f"{' -> '.join(best)} is {fmt(dist[target])} m {s.form.without}", field)
    return dist, math.inf if cutoff is None else cutoff


def _rejoin_nearest(s: EntrySubject, j: int, d, dist: dict, cutoff: float) -> None:
    """``rejoin_not_nearest`` for detour ``j``: its rejoin index is the policy's among the
    candidates, indices after its step whose rest of the path avoids the step's edge."""
    orig, t, m, policy = s.orig, d.step, d.rejoin_index, s.run.gt_policy
    if policy is None:
        return
    own = {(orig[t], orig[t + 1]), (orig[t + 1], orig[t])}
    admissible, tail_cut = [], False
    for i in range(len(orig) - 1, t, -1):
        tail_cut = tail_cut or (i < len(orig) - 1 and (orig[i], orig[i + 1]) in own)
        if not tail_cut:
            admissible.append(i)
    expected = None
    if policy == "local-detour":
        expected = admissible[-1]  # the first candidate: t + 1 on a simple path
    elif policy == "replan":
        expected = len(orig) - 1
    else:
        reach = [(dist[orig[i]], i) for i in admissible
                 if orig[i] in dist and dist[orig[i]] <= cutoff]
        if reach:  # (empty only when m is no candidate and every candidate lies farther)
            nearest = min(x for x, _ in reach)
            expected = min(i for x, i in reach if x <= nearest + LENGTH_TOL)
    if expected == m:
        return
    field, u = s.field(s.form.rejoin_index(j)), orig[t]
    if policy != "rejoin":
        s.add("rejoin_not_nearest", f"rejoins at original_path[{m}] {orig[m]}, but the {policy} "
              f"policy rejoins at original_path[{expected}] {orig[expected]}", field)
        return
    why = [] if m in admissible else [
        f"index {m} is no candidate (the original path uses {s.form.edge_of(t)} after it)"]
    if expected is not None:
        why.insert(0, f"original_path[{expected}] {orig[expected]} is nearer to {u} "
                   f"{s.form.without} ({fmt(dist[orig[expected]])} m, the detour "
                   f"{fmt(s.detour_lengths[j])} m)")
    s.add("rejoin_not_nearest", f"rejoins at original_path[{m}] {orig[m]}, but "
          + "; ".join(why), field)


@check("entry", "radius", requires=_S)
def radius(s: EntrySubject) -> None:
    """perturbation.radius is the manifest's r for the scan; with the graph, each
    nearest_alternative is recomputed from the positions; each is within r (Algorithm 1)."""
    issues, cuts, edges = [], s.cuts, s.cuts.deleted_edges
    want, r = s.run.expected_radius(s.e["scan"]), cuts.radius
    if want is not UNKNOWN and r != want:
        issues.append(f"perturbation.radius is {fmt(r)}, but the manifest's r for scan "
                      f"{s.e['scan']} is {fmt(want)}")
        r = want
    alts = list(cuts.nearest_alternatives)
    if len(alts) != len(edges):
        issues.append(f"{len(alts)} nearest_alternatives for {len(edges)} deleted edges")
        alts = (alts + [None] * len(edges))[:len(edges)]
    for q, (a, b) in enumerate(edges if s.graph is not None else ()):
        if a in s.graph.G and b in s.graph.G:
            real, alt = s.graph.alternative(a, b), alts[q]
            if (real is None) != (alt is None) or (
                real is not None and abs(real - alt) > LENGTH_TOLERANCE
            ):
                issues.append(f"{s.form.alternative(q)} is {fmt(alt)}, but the nearest other "
                              f"neighbour of {a} lies {fmt(real)} m from {b}")
            alts[q] = real
    if r is not None and r is not UNKNOWN:
        issues += [f"no other neighbour of {a} lies within r = {fmt(r)} m of {b} (the nearest: "
                   f"{fmt(alt)} m)" for (a, b), alt in zip(edges, alts)
                   if alt is None or not alt < r]
    if issues:
        s.add("radius", "; ".join(issues), "perturbation")
