"""The real Matterport3D simulator (``make mattersim``) and the adapters around it: per-slot
edge blocking (:class:`PerturbedSimulator`) and the v0.1 API (:class:`SimulatorV01`)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from pp_r2r.adapters import BlockedMoveError, PerturbedSimulator, SimulatorV01
from pp_r2r.adapters import mattersim_v01
from pp_r2r.io.connectivity import ConnectivityStore

pytestmark = pytest.mark.realdata

SCAN = "8194nk5LbLH"


def simulator(MatterSim, conn: Path, tmp: Path, batch: int = 1):
    sim = MatterSim.Simulator()
    sim.setRenderingEnabled(False)
    sim.setNavGraphPath(str(conn))
    sim.setDatasetPath(str(tmp))  # no house images: rendering is off
    sim.setDiscretizedViewingAngles(True)
    sim.setRestrictedNavigation(False)  # every neighbour, whatever the heading
    sim.setBatchSize(batch)
    sim.initialize()
    return sim


@pytest.fixture(scope="module")
def house(real_data, mattersim, tmp_path_factory):
    """The real graph of :data:`SCAN`, a viewpoint ``u`` with at least three neighbours, one of
    them ``v``, and an item that deletes ``(u, v)``."""
    conn = real_data / "connectivity"
    G = ConnectivityStore(conn).graph(SCAN)
    u = next(n for n in G if G.degree(n) >= 3)
    v = sorted(G.adj[u])[1]
    item = {"scan": SCAN, "path": [u, v], "perturbation": {
        "step": 0, "deleted_edge": [u, v], "rejoin_index": 1, "rejoin_node": v,
        "detour": [u, v], "detour_length": 1.0}}
    return conn, G, u, v, item, tmp_path_factory.mktemp("scans")


def names(state) -> list[str]:
    return [loc.viewpointId for loc in state.navigableLocations]


def test_mattersim_adjacency_is_the_graph(mattersim, house):
    conn, G, u, v, item, tmp = house
    sim = simulator(mattersim, conn, tmp)
    for n in list(G)[:25]:
        sim.newEpisode([SCAN], [n], [0.0], [0.0])
        seen = names(sim.getState()[0])
        assert seen[0] == n and sorted(seen[1:]) == sorted(G.adj[n])


def test_perturbed_simulator_hides_each_slots_deleted_edges(mattersim, house):
    conn, G, u, v, item, tmp = house
    sim = PerturbedSimulator(simulator(mattersim, conn, tmp, batch=2))
    sim.newEpisode([SCAN, SCAN], [u, u], [0.0, 0.0], [0.0, 0.0],
                   items=[item, {"scan": SCAN, "path": [u]}])
    based, free = sim.getState()
    assert v not in names(based) and v in names(free)
    assert sorted(names(based)) == sorted(set(names(free)) - {v})
    assert based.location.viewpointId == u and based.scanId == SCAN
    # indices are positions in the lists getState() returned
    k = len(based.navigableLocations) - 1
    target_b, target_f = names(based)[k], names(free)[1]
    sim.makeAction([k, 1], [0.0, 0.0], [0.0, 0.0])
    assert [s.location.viewpointId for s in sim.getState()] == [target_b, target_f]
    sim.newEpisode([SCAN, SCAN], [u, u], [0.0, 0.0], [0.0, 0.0])  # the items stay
    n = len(sim.getState()[0].navigableLocations)
    with pytest.raises(BlockedMoveError, match=f"batch slot 0: action index {n} at {u} is not"):
        sim.makeAction([n, 1], [0.0, 0.0], [0.0, 0.0])
    assert [s.location.viewpointId for s in sim.getState()] == [u, u]  # no slot moved


def test_perturbed_simulator_guard_refuses_a_move_along_a_deleted_edge(mattersim, house):
    conn, G, u, v, item, tmp = house
    sim = PerturbedSimulator(simulator(mattersim, conn, tmp), hide=False)
    sim.newEpisode([SCAN], [u], [0.0], [0.0], items=[item])
    listed = names(sim.getState()[0])
    assert v in listed  # the simulator's own list and indices
    with pytest.raises(BlockedMoveError, match=f"moves from {u} to {v}, along a deleted edge"):
        sim.makeAction([listed.index(v)], [0.0], [0.0])
    other = next(k for k, n in enumerate(listed) if n not in (u, v))
    sim.makeAction([other], [0.0], [0.0])
    assert sim.getState()[0].location.viewpointId == listed[other]
    with pytest.raises(ValueError, match="batch slot 0: new episode in scan ZMojNkEp431, but "
                                         f"its item is of scan {SCAN}"):
        sim.newEpisode(["ZMojNkEp431"], ["2f4d90acd4024c269fb0efe49a8ac540"], [0.0], [0.0])


def test_v01_api_on_a_v02_build(mattersim, house):
    conn, G, u, v, item, tmp = house
    sim = mattersim_v01.Simulator()
    assert isinstance(sim, SimulatorV01)
    for call in (lambda: sim.setRenderingEnabled(False), lambda: sim.setNavGraphPath(str(conn)),
                 lambda: sim.setDatasetPath(str(tmp)), lambda: sim.setRestrictedNavigation(False),
                 lambda: sim.setDiscretizedViewingAngles(True), sim.init):
        call()
    sim.newEpisode(SCAN, u, math.radians(90), 0.0)
    state = sim.getState()  # one state, not a list
    assert state.location.viewpointId == u and state.viewIndex == 15
    sim.makeAction(0, 1.0, 0.0)  # turn right 30 degrees
    assert sim.getState().viewIndex == 16
    nearest = sim.getState().navigableLocations[1].viewpointId
    sim.makeAction(1, 0.0, 0.0)
    assert sim.getState().location.viewpointId == nearest
    assert mattersim_v01.ViewPoint is mattersim.ViewPoint
    blocked = SimulatorV01(PerturbedSimulator(simulator(mattersim, conn, tmp)))
    blocked.setItem(item)
    blocked.newEpisode(SCAN, u, 0.0, 0.0)
    assert v not in names(blocked.getState())


def test_make_mattersim_without_a_source_says_where_to_get_it(tmp_path):
    """``make mattersim`` with no ``MATTERSIM_SRC``: one message naming the repository to clone
    and the variable to pass, before anything is built; a folder that is no checkout is named."""
    import os
    import subprocess

    root = Path(__file__).resolve().parent.parent
    env = {k: v for k, v in os.environ.items() if k != "MATTERSIM_SRC"}
    run = subprocess.run(["bash", str(root / "tools" / "mattersim.sh")], capture_output=True,
                         text=True, env=env)
    assert run.returncode == 1
    assert "git clone https://github.com/peteanderson80/Matterport3DSimulator" in run.stderr
    assert "make mattersim MATTERSIM_SRC=/path/to/Matterport3DSimulator" in run.stderr
    run = subprocess.run(["bash", str(root / "tools" / "mattersim.sh"), str(tmp_path)],
                         capture_output=True, text=True, env=env)
    assert run.returncode == 1
    assert f"{tmp_path} is not a Matterport3DSimulator checkout" in run.stderr
