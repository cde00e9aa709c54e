"""PP-R2R inside the agent codebases (EnvDrop, Recurrent-VLN-BERT, HAMT, DUET): the few calls
that a 2-5 line patch of each needs (see ``docs/agents/``). Importing this needs neither torch
nor the simulator.

* :func:`deleted_edges`, :func:`is_blocked`: an item's deleted edges (both entry forms,
  ``--deletions K`` included; a per-free item blocks nothing);
* :func:`filter_candidates`: the candidates a codebase's ``make_candidate`` returned, less those
  along a deleted edge (candidate dicts or MatterSim ``ViewPoint`` objects, each kept whole);
* :class:`EpisodeGraphs`: per-episode ``distances(item)[a][b]`` and ``paths(item)[a][b]`` that
  drop in for ``shortest_distances[scan]`` / ``shortest_paths[scan]``, and the teacher
  (:meth:`EpisodeGraphs.teacher`: the PP-R2R path by step index, else a shortest path to the
  goal on the episode's graph), and :class:`MoveCounter`, its step index where an environment
  does not count steps, and :func:`next_on_path`, the teacher-forcing target of a model that
  masks the nodes it visited (DUET);
* :func:`refused_walk`: a trajectory as the environment leaves it, its first move along a
  deleted edge refused (what the patched evaluators score, as ``pp-r2r eval`` does), and
  :func:`episode_length`: the steps the longest path of a split needs (the patches' horizon);
* NDH items (CVDN's entries, PP-NDH or plain) are read the same way, on their path
  (:func:`item_path`: a PP-NDH episode's cut field; ``EpisodeGraphs(..., path_field=...)``
  chooses a plain entry's);
* :class:`PerturbedSimulator`, a MatterSim v0.2 simulator that blocks each batch slot's deleted
  edges, and :mod:`pp_r2r.adapters.mattersim_v01`, the v0.1 API on a v0.2 build.

>>> from pp_r2r import adapters
>>> item = {"scan": "s", "path": ["a", "e", "b"],
...         "perturbation": {"deleted_edge": ["a", "b"], "step": 0, "rejoin_index": 1,
...                          "rejoin_node": "b", "detour": ["a", "e", "b"], "detour_length": 2}}
>>> adapters.is_blocked(item, "b", "a"), adapters.filter_candidates(item, "a", [{"viewpointId": "b"}])
(True, [])
"""

from pp_r2r.adapters.edges import (candidate_viewpoint, deleted_edges, episode_length,
                                   filter_candidates, is_blocked, item_path, refused_walk)
from pp_r2r.adapters.graphs import Distances, EpisodeGraphs, MoveCounter, Paths, next_on_path
from pp_r2r.adapters.simulator import BlockedMoveError, PerturbedSimulator, SimulatorV01

__all__ = [
    "BlockedMoveError",
    "Distances",
    "EpisodeGraphs",
    "MoveCounter",
    "Paths",
    "PerturbedSimulator",
    "SimulatorV01",
    "candidate_viewpoint",
    "deleted_edges",
    "episode_length",
    "filter_candidates",
    "is_blocked",
    "item_path",
    "next_on_path",
    "refused_walk",
]
