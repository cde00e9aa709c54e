"""Each episode's navigation graph for the codebases: distances, shortest paths and the teacher.

The VLN codebases index shortest-path tables of the *scan's* graph as
``shortest_distances[scan][a][b]`` and ``shortest_paths[scan][a][b]`` (``self.distances`` and
``self.paths`` in EnvDrop and Recurrent-VLN-BERT). On PP-R2R those numbers are wrong: the
episode's graph lacks its deleted edges. :class:`EpisodeGraphs` gives, per item, views that
drop in for ``shortest_distances[scan]`` and ``shortest_paths[scan]``:

* ``distances(item)[a][b]``: the shortest-path length from ``a`` to ``b`` on the graph without
  the item's deleted edges (metres), ``paths(item)[a][b]`` a shortest path (a list, both ends
  included);
* they are read-only mappings, computed lazily (a distance row when first asked for), and raise
  ``KeyError`` where the networkx dicts do: an unknown viewpoint, or one the graph cannot reach;
* they are cached per scan and per set of deleted edges, never per scan alone: two episodes of a
  scan with different deleted edges never share a row.

The graphs come from the codebase's own ``load_nav_graphs`` dict (``{scan: networkx.Graph}``
with ``position`` and ``weight``), or from a connectivity folder.

An NDH item (CVDN's entry, no ``path``) is an episode of its path
(:func:`~pp_r2r.adapters.edges.item_path`: a PP-NDH episode's cut field, else the field
``path_field`` chooses), its graph the scan's less the episode's deleted edges (a plain NDH
entry: the whole graph); the teacher follows that path by step index, and off it goes to the
path's last viewpoint, as CVDN's teacher goes to the end of the chosen path.

>>> import networkx as nx
>>> G = nx.Graph()
>>> G.add_weighted_edges_from([("a", "b", 1.0), ("b", "c", 1.0), ("a", "e", 1.0),
...                            ("e", "f", 1.0), ("f", "b", 1.0)])
>>> graphs = EpisodeGraphs({"house": G})
>>> item = {"scan": "house", "path": ["a", "e", "f", "b", "c"],
...         "perturbation": {"deleted_edge": ["a", "b"], "step": 0, "rejoin_index": 1,
...                          "rejoin_node": "b", "detour": ["a", "e", "f", "b"],
...                          "detour_length": 3.0}}
>>> graphs.distances(item)["a"]["c"], graphs.paths(item)["a"]["b"]
(4.0, ['a', 'e', 'f', 'b'])
>>> graphs.distances({"scan": "house", "path": ["a", "b", "c"]})["a"]["c"]
2.0
>>> graphs.teacher(item, "a", t=0), graphs.teacher(item, "b", t=3), graphs.teacher(item, "c", t=4)
('e', 'c', 'c')

The same episode as CVDN's NDH entry cut on ``planner_path`` (PP-NDH):

>>> ndh = {"scan": "house", "inst_idx": 1000000000007000, "end_panos": ["c"],
...        "planner_path": ["a", "e", "f", "b", "c"], "original_planner_path": ["a", "b", "c"],
...        "original_inst_idx": 7, "perturbation": item["perturbation"]}
>>> graphs.distances(ndh)["a"]["b"], graphs.teacher(ndh, "a", t=0), graphs.teacher(ndh, "e")
(3.0, 'e', 'f')
"""

import math
import os
from collections import OrderedDict
from collections.abc import Mapping as MappingABC
from typing import Collection, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple, Union

import networkx as nx

from pp_r2r.adapters.edges import deleted_edges, item_path
from pp_r2r.core import metrics
from pp_r2r.core.ndh import DEFAULT_PATH_FIELD, PATH_FIELDS
from pp_r2r.core.navigation import NavEpisode, ScanTables
from pp_r2r.io.connectivity import ConnectivityStore

__all__ = ["EpisodeGraphs", "Distances", "Paths", "MoveCounter", "next_on_path"]

VIEW_CACHE_SIZE = 512
"""Episode graphs (scan and set of deleted edges) whose views an :class:`EpisodeGraphs` keeps."""


class _Row(MappingABC):
    """``view[a]``: a mapping ``b ->`` value, over the viewpoints reachable from ``a``."""

    def __init__(self, view: "_View", source: int):
        self._view, self._source = view, source

    def __getitem__(self, target: str):
        return self._view._value(self._source, target)

    def __iter__(self) -> Iterator[str]:
        row, nodes = self._view._row(self._source), self._view._nodes
        return (nodes[j] for j in range(len(nodes)) if math.isfinite(row[j]))

    def __len__(self) -> int:
        return sum(1 for _ in self)


class _View(MappingABC):
    """A mapping ``a -> b -> value`` over one episode's graph (see :class:`Distances`)."""

    def __init__(self, ep: NavEpisode):
        self.episode = ep
        self._nodes = ep.tables.nodes
        self._index = ep.tables.index

    def __getitem__(self, source: str) -> _Row:
        try:
            return _Row(self, self._index[source])
        except KeyError:
            raise KeyError(source) from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._nodes)

    def __len__(self) -> int:
        return len(self._nodes)

    def _row(self, source: int):
        return self.episode.distances.row(source)

    def _target(self, source: int, target: str) -> int:
        j = self._index.get(target)
        if j is None or not math.isfinite(self._row(source)[j]):
            raise KeyError(target)
        return j

    def _value(self, source: int, target: str):  # pragma: no cover - overridden
        raise NotImplementedError


class Distances(_View):
    """``view[a][b]``: the shortest-path length from ``a`` to ``b`` in one episode (metres)."""

    def _value(self, source: int, target: str) -> float:
        return float(self._row(source)[self._target(source, target)])


class Paths(_View):
    """``view[a][b]``: a shortest path from ``a`` to ``b`` in one episode, both ends included."""

    def _value(self, source: int, target: str) -> List[str]:
        self._target(source, target)
        return self.episode.shortest_path(self._nodes[source], target)


class EpisodeGraphs:
    """The graph of every episode: the scan's graph less the item's deleted edges.

    Parameters
    ----------
    graphs : mapping of scan -> networkx.Graph, or path
        The codebase's own graphs (``load_nav_graphs(...)``: edges with ``weight``), or a
        connectivity folder (read one scan at a time, when first used).
    path_field : {"planner_path", "player_path", "trusted_path"}
        The path of an NDH item that is no PP-NDH episode (CVDN's ``--path_type``; a PP-NDH
        episode's is its cut field).

    Notes
    -----
    A scan's all-pairs table is computed once (see :mod:`pp_r2r.core.navigation`); an episode's
    rows are re-solved from it only where its deleted edges change them. Views of the last
    :data:`VIEW_CACHE_SIZE` edge sets are kept; a view already handed out stays valid.
    """

    def __init__(self, graphs: Union[Mapping[str, nx.Graph], str, "os.PathLike"],
                 path_field: str = DEFAULT_PATH_FIELD):
        if path_field not in PATH_FIELDS:
            raise ValueError(f"path_field must be one of {PATH_FIELDS}, not {path_field!r}")
        self.path_field = path_field
        if isinstance(graphs, (str, os.PathLike)):
            graphs = _Store(ConnectivityStore(graphs))
        self._graphs = graphs
        self._tables: Dict[str, ScanTables] = {}
        self._views: "OrderedDict[tuple, Tuple[Distances, Paths]]" = OrderedDict()

    def tables(self, scan: str) -> ScanTables:
        """The tables of ``scan``'s whole graph (built on first use)."""
        t = self._tables.get(scan)
        if t is None:
            t = self._tables[scan] = ScanTables(self._graphs[scan])
        return t

    def episode(self, item: Mapping) -> NavEpisode:
        """The item's :class:`~pp_r2r.core.navigation.NavEpisode` (both entry forms; an NDH
        item on its path, :func:`~pp_r2r.adapters.edges.item_path`)."""
        entry = {"scan": item["scan"], "path": item_path(item, self.path_field),
                 "heading": item.get("heading", 0)}
        edges = deleted_edges(item)
        if edges:
            entry["perturbation"] = {"deleted_edges": [list(e) for e in edges]}
        return NavEpisode(self.tables(item["scan"]), entry)

    def _pair(self, item: Mapping) -> Tuple[Distances, Paths]:
        key = (item["scan"], frozenset(frozenset(e) for e in deleted_edges(item)))
        pair = self._views.get(key)
        if pair is None:
            ep = self.episode(item)
            pair = self._views[key] = (Distances(ep), Paths(ep))
            if len(self._views) > VIEW_CACHE_SIZE:
                self._views.popitem(last=False)
        else:
            self._views.move_to_end(key)
        return pair

    def distances(self, item: Mapping) -> Distances:
        """Drops in for ``shortest_distances[item["scan"]]``: ``[a][b]`` in metres."""
        return self._pair(item)[0]

    def paths(self, item: Mapping) -> Paths:
        """Drops in for ``shortest_paths[item["scan"]]``: ``[a][b]`` a list of viewpoints."""
        return self._pair(item)[1]

    def ndtw(self, item: Mapping, prediction: List[str],
             reference: Optional[List[str]] = None) -> float:
        """nDTW of ``prediction`` (viewpoints) against ``reference`` (default: the item's
        path) on the episode's graph, in metres, consecutive repeats merged: the nDTW of
        ``pp-r2r eval`` (:mod:`pp_r2r.core.metrics`), for the codebases' nDTW rewards.

        >>> import networkx as nx
        >>> G = nx.Graph()
        >>> G.add_weighted_edges_from([("a", "b", 1.0), ("b", "c", 1.0), ("a", "c", 5.0)])
        >>> item = {"scan": "s", "path": ["a", "b", "c"]}
        >>> EpisodeGraphs({"s": G}).ndtw(item, ["a", "a", "c"]) == math.exp(-1.0 / 9)
        True
        """
        d = self.distances(item)
        ref = item_path(item, self.path_field) if reference is None else reference
        costs = metrics.cost_matrix(metrics.collapse_stays(prediction), ref,
                                    lambda a, b: d[a][b])
        return metrics.ndtw(costs)

    def teacher(self, item: Mapping, viewpoint: str, t: Optional[int] = None) -> Optional[str]:
        """The teacher's next viewpoint (``viewpoint`` itself means stop).

        While the agent is on the item's ``path`` *by step index* (``path[t] == viewpoint``
        after ``t`` moves) the next viewpoint of the path: a PP-R2R path may revisit a
        viewpoint (5 % of train, 11 % of val_unseen), so ``path.index(viewpoint)`` would send
        it round the loop again. Otherwise (off the path, or ``t`` not known) the first hop of
        a shortest path to the goal on the episode's graph: the goal's own viewpoint there,
        ``None`` where the goal cannot be reached (never, from a viewpoint the agent walked to
        on the episode's graph). An NDH item's path is
        :func:`~pp_r2r.adapters.edges.item_path`'s.
        """
        path = item_path(item, self.path_field)
        if t is not None and 0 <= t < len(path) and path[t] == viewpoint:
            return path[t + 1] if t + 1 < len(path) else viewpoint
        return self.episode(item).teacher(viewpoint)


class MoveCounter:
    """The number of moves each batch slot has made since its episode began: the teacher's
    step index ``t``, for codebases whose environment does not count steps (EnvDrop,
    Recurrent-VLN-BERT). Make one per batch at ``newEpisodes`` from the start viewpoints,
    and call it with each slot's viewpoint every time the slots are observed.

    >>> moves = MoveCounter(["a", "x"])
    >>> moves(0, "a"), moves(0, "b"), moves(0, "b"), moves(0, "a"), moves(1, "x")
    (0, 1, 1, 2, 0)
    """

    def __init__(self, starts):
        self._at = list(starts)
        self._moves = [0] * len(self._at)

    def __call__(self, slot: int, viewpoint: str) -> int:
        if viewpoint != self._at[slot]:
            self._at[slot] = viewpoint
            self._moves[slot] += 1
        return self._moves[slot]


def next_on_path(path: Sequence[str], position: int,
                 choosable: Collection[str]) -> Tuple[int, Optional[str]]:
    """``(index, viewpoint)``: the first viewpoint of ``path`` after index ``position`` that is
    ``choosable``, or ``(position, None)`` (stop) where none is.

    The teacher-forcing target of a model that chooses only among some nodes: DUET moves to a
    node of its map and masks the ones it has visited (``--enc_full_graph``) or leaves them out.
    On a path that revisits a viewpoint (5 % of PP-R2R train, 11 % of val_unseen with
    ``--radius none``) the path's next viewpoint may be a visited one; the target is then the
    next viewpoint of the path that is still choosable (every one after a visited viewpoint is
    on the map: it neighbours one), and ``index`` is where the episode is on its path next.

    >>> path = ["a", "b", "f", "b", "f", "g", "c"]
    >>> next_on_path(path, 0, {"b", "e"}), next_on_path(path, 2, {"g", "c"})
    ((1, 'b'), (5, 'g'))
    >>> next_on_path(path, 6, {"x"}), next_on_path(path, 5, set())
    ((6, None), (5, None))
    """
    for k in range(position + 1, len(path)):
        if path[k] in choosable:
            return k, path[k]
    return position, None


class _Store:
    """A connectivity folder as a mapping scan -> graph (``KeyError`` for an unknown scan)."""

    def __init__(self, store: ConnectivityStore):
        self.store = store

    def __getitem__(self, scan: str) -> nx.Graph:
        return self.store.graph(scan)
