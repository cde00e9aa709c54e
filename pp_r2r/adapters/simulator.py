"""The Matterport3D simulator with each episode's deleted edges blocked, and its v0.1 API.

MatterSim's navigation graph is one process-wide singleton (the first ``setNavGraphPath``
wins), so an episode's edges cannot be deleted by editing connectivity files: they are blocked
here, per batch slot, around a MatterSim v0.2 ``Simulator``. Nothing here imports MatterSim
until a :class:`SimulatorV01` is made without a simulator to wrap.

:class:`PerturbedSimulator` wraps a v0.2 simulator (``newEpisode``/``makeAction`` take lists,
``getState()`` returns one state per batch slot) and is told each slot's item (``items=`` of
:meth:`PerturbedSimulator.newEpisode`, or :meth:`PerturbedSimulator.setItems`):

* ``hide=True`` (the default): ``getState()`` leaves out of each slot's
  ``navigableLocations`` the viewpoints across one of its deleted edges, and ``makeAction``'s
  indices are positions in those filtered lists (MatterSim's own contract: "an index into
  ``navigableLocations``"), passed on to the simulator as its own indices. An index past the
  filtered list raises :class:`BlockedMoveError`.
* ``hide=False``: ``getState()`` is the simulator's, indices are its own, and a ``makeAction``
  onto a viewpoint across a deleted edge raises :class:`BlockedMoveError` instead of walking
  it: a guard for codebases whose cached candidates hold indices into the unfiltered lists.

:class:`SimulatorV01` gives EnvDrop and Recurrent-VLN-BERT, written for MatterSim v0.1
(``init()``, scalar ``newEpisode``/``makeAction``, one state from ``getState()``), a v0.2
build: ``from pp_r2r.adapters import mattersim_v01 as MatterSim`` where they
``import MatterSim``.
"""

from typing import List, Mapping, Optional, Sequence, Set

from pp_r2r.adapters.edges import deleted_edges

__all__ = ["BlockedMoveError", "PerturbedSimulator", "SimulatorV01"]


class BlockedMoveError(ValueError):
    """A move along one of the episode's deleted edges, or to no visible location."""


class _State:
    """A simulator state whose ``navigableLocations`` leaves out the blocked viewpoints."""

    def __init__(self, state, locations: List):
        self._state = state
        self.navigableLocations = locations

    def __getattr__(self, name: str):
        return getattr(self._state, name)


def _blocked_from(item: Optional[Mapping], viewpoint: str) -> Set[str]:
    if item is None:
        return set()
    out = set()
    for a, b in deleted_edges(item):
        if a == viewpoint:
            out.add(b)
        elif b == viewpoint:
            out.add(a)
    return out


class PerturbedSimulator:
    """A MatterSim v0.2 ``Simulator`` that blocks each batch slot's deleted edges.

    Parameters
    ----------
    sim : MatterSim.Simulator
        Configured or not; every method this class does not define is the simulator's.
    hide : bool
        Hide the blocked viewpoints from ``getState()`` (indices into the filtered lists), or
        keep the simulator's lists and indices and only refuse moves along deleted edges.
    """

    def __init__(self, sim, hide: bool = True):
        self.sim = sim
        self.hide = hide
        self.items: List[Optional[Mapping]] = []

    def __getattr__(self, name: str):
        return getattr(self.sim, name)

    def setItems(self, items: Sequence[Optional[Mapping]]) -> None:
        """The item (R2R or PP-R2R entry; ``None``: nothing blocked) of each batch slot."""
        self.items = list(items)

    def newEpisode(self, scanId, viewpointId, heading, elevation, items=None) -> None:
        """``Simulator.newEpisode``; ``items`` (one per slot) replaces the slots' items.

        Raises ``ValueError`` where a slot's item is of another scan (a stale item).
        """
        if items is not None:
            self.setItems(items)
        for i, scan in enumerate(scanId):
            item = self._item(i)
            if item is not None and item.get("scan", scan) != scan:
                raise ValueError(f"batch slot {i}: new episode in scan {scan}, but its item is "
                                 f"of scan {item['scan']} - pass items= for the new episodes")
        self.sim.newEpisode(scanId, viewpointId, heading, elevation)

    def _item(self, i: int) -> Optional[Mapping]:
        return self.items[i] if i < len(self.items) else None

    def getState(self) -> list:
        """One state per slot; with ``hide``, without the locations across deleted edges."""
        states = self.sim.getState()
        if not self.hide:
            return states
        out = []
        for i, s in enumerate(states):
            blocked = _blocked_from(self._item(i), s.location.viewpointId)
            locations = [v for v in s.navigableLocations if v.viewpointId not in blocked]
            out.append(_State(s, locations) if blocked else s)
        return out

    def makeAction(self, index, heading, elevation) -> None:
        """``Simulator.makeAction``; raises :class:`BlockedMoveError` (and moves no slot) for a
        move along a deleted edge or, with ``hide``, to no visible location."""
        states = self.sim.getState()
        raw = []
        for i, (k, s) in enumerate(zip(index, states)):
            here = s.location.viewpointId
            blocked = _blocked_from(self._item(i), here)
            if self.hide and blocked:
                visible = [n for n, v in enumerate(s.navigableLocations)
                           if v.viewpointId not in blocked]
                if not 0 <= k < len(visible):
                    raise BlockedMoveError(
                        f"batch slot {i}: action index {k} at {here} is not one of its "
                        f"{len(visible)} navigable locations (the episode's deleted edges to "
                        f"{', '.join(sorted(blocked))} are hidden)")
                k = visible[k]
            elif 0 <= k < len(s.navigableLocations) and \
                    s.navigableLocations[k].viewpointId in blocked:
                raise BlockedMoveError(
                    f"batch slot {i}: action index {k} moves from {here} to "
                    f"{s.navigableLocations[k].viewpointId}, along a deleted edge of the episode")
            raw.append(k)
        self.sim.makeAction(raw, heading, elevation)


class SimulatorV01:
    """The MatterSim v0.1 API on a v0.2 simulator (batch size 1).

    ``init()`` is ``initialize()``; ``newEpisode(scanId, viewpointId, heading, elevation)`` and
    ``makeAction(index, heading, elevation)`` take scalars; ``getState()`` returns the one
    state. Every other method is the wrapped simulator's (``setRenderingEnabled``,
    ``setNavGraphPath``...). ``sim`` defaults to a new ``MatterSim.Simulator()``; a
    :class:`PerturbedSimulator` may be given, and :meth:`setItem` then sets its item.
    """

    def __init__(self, sim=None):
        if sim is None:
            import MatterSim

            sim = MatterSim.Simulator()
        self.sim = sim

    def __getattr__(self, name: str):
        return getattr(self.sim, name)

    def init(self) -> None:
        self.sim.initialize()

    def setItem(self, item: Optional[Mapping]) -> None:
        self.sim.setItems([item])

    def newEpisode(self, scanId: str, viewpointId: str, heading: float, elevation: float):
        self.sim.newEpisode([scanId], [viewpointId], [heading], [elevation])

    def makeAction(self, index: int, heading: float, elevation: float) -> None:
        self.sim.makeAction([index], [heading], [elevation])

    def getState(self):
        return self.sim.getState()[0]
