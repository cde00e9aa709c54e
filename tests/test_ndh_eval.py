"""``eval`` on NDH and PP-NDH splits: Goal Progress and success in the goal region, by hand.

The house (unit grid, metres; the goal region is {d, t})::

    a --- b --- c --- d --- t
    |     |     |
    e --- f --- g

Episode 108000 deletes a-b from the planner path a-b-c-d; its ground truth is a-e-f-b-c-d.
From a the region is 3 m away on the full graph and 5 m without a-b.
"""

from __future__ import annotations

import orjson
import pytest
from click.testing import CliRunner

from conftest import sources
from pp_r2r.builder import build_dataset
from pp_r2r.cli import cli
from pp_r2r.evaluate import evaluate
from pp_r2r.errors import AnnotationError
from test_ndh_build import ndh_entry, ndh_inputs  # noqa: F401 (a fixture)

EP = 10**12 + 108_000


@pytest.fixture
def built(ndh_inputs, tmp_path):  # noqa: F811
    conn, val = ndh_inputs
    result = build_dataset(conn, sources([val]), tmp_path / "out", radius="none")
    return conn, result.directory


def _traj(*vps):
    return [[v, 0.0, 0.0] for v in vps]


def _records(conn, directory, trajectories: dict, graph="episode"):
    entries = orjson.loads((directory / "val_seen.json").read_bytes())
    others = {e["inst_idx"]: e["planner_path"] for e in entries}
    preds = [{"inst_idx": i, "trajectory": _traj(*trajectories.get(i, others[i][:1]))}
             for i in others]  # CVDN's predictions: inst_idx, an integer
    res = evaluate(directory, "val_seen", preds, connectivity=conn, graph=graph)
    return {r["path_id"]: r for r in res.episodes}, res.summary


@pytest.mark.parametrize("graph, walk, gp, sr_region, spl_region", [
    ("episode", "aefbcd", 5.0, True, 1.0),   # the ground truth: from 5 m to 0
    ("full", "aefbcd", 3.0, True, 0.6),      # 3 m to 0, walked in 5 m
    ("episode", "aef", 2.0, False, 0.0),     # f is 3 m from d (f-g-c-d or f-b-c-d)
    ("full", "aef", 0.0, False, 0.0),
    ("episode", "a", 0.0, False, 0.0),       # the stop baseline
    ("episode", "abc", 0.0, False, 0.0),     # a-b refused: scored as stopped at a
    ("full", "abc", 2.0, False, 0.0),        # no edge deleted: c is 1 m from d
    ("episode", "aefbcdt", 5.0, True, 5 / 6),  # ends at t, also in the region
])
def test_goal_progress_by_hand(built, graph, walk, gp, sr_region, spl_region):
    conn, directory = built
    recs, _ = _records(conn, directory, {EP: list(walk)}, graph)
    r = recs[EP]
    assert r["goal_progress"] == pytest.approx(gp)
    assert r["region_success"] is sr_region
    assert r["region_spl"] == pytest.approx(spl_region)
    assert r["region_distance"] == pytest.approx(5.0 if graph == "episode" else 3.0)


def test_summary_means_and_cvdn_metrics(built):
    conn, directory = built
    recs, s = _records(conn, directory, {EP: list("aefbc")})
    # NE/SR/OSR are to the chosen path's last viewpoint d (CVDN): c is 1 m from it
    assert recs[EP]["nav_error"] == pytest.approx(1.0) and recs[EP]["success"]
    assert recs[EP]["region_oracle_success"] is False
    assert s["path_field"] == "planner_path"
    assert s["ndh"]["GP"] == pytest.approx(4.0 / s["num_episodes"])  # 5 - 1; others stop
    assert list(s["ndh"]) == ["GP", "SR_region", "OSR_region", "SPL_region"]


def test_plain_ndh_is_per_free_with_the_chosen_path(ndh_inputs):  # noqa: F811
    conn, val = ndh_inputs
    preds = [{"instr_id": "108", "trajectory": _traj("a", "b", "c")},
             {"inst_idx": 7, "trajectory": _traj("e", "f", "b")}]
    s = evaluate(val, None, preds, connectivity=conn, path_field="trusted_path").summary
    assert s["setting"] == "per-free" and s["path_field"] == "trusted_path"
    # 108 trusts the player (ends at c: NE 0); 7 the planner (ends at c, b is 1 m away)
    assert s["metrics"]["NE"] == pytest.approx(0.5)
    # GP: 108 from 3 m to 1 m; 7 from e (e-f-g-c-d, 4 m) to b (2 m)
    assert s["ndh"]["GP"] == pytest.approx(2.0)
    oracle = evaluate(val, None, baseline="oracle", connectivity=conn).summary
    assert oracle["metrics"]["SR"] == 100.0
    assert oracle["ndh"]["SR_region"] == 50.0  # only 108's planner path ends in {d, t}


def test_an_ndh_split_without_a_goal_region_cannot_be_scored(ndh_inputs, tmp_path):  # noqa: F811
    conn, _ = ndh_inputs
    test = tmp_path / "test.json"
    entry = ndh_entry(9, ["a", "b"], ["a", "b"])
    del entry["end_panos"]
    test.write_bytes(orjson.dumps([entry]))
    with pytest.raises(AnnotationError, match=r"entry 0 \(inst_idx 9\): field 'end_panos' is "
                       "missing or not a non-empty list"):
        evaluate(test, None, baseline="stop", connectivity=conn)


def test_cli_table_has_the_ndh_rows(built):
    conn, directory = built
    r = CliRunner().invoke(cli, ["eval", "--dataset", str(directory), "--split", "val_seen",
                                 "--oracle", "--connectivity", str(conn), "-q"])
    assert r.exit_code == 0, r.output
    rows = {line.split("|")[1].strip(): line.split("|")[2].strip()
            for line in r.stdout.splitlines() if line.startswith("| ")}
    assert rows["SR_region (%)"] == "40.00"  # 108's two episodes end at d; 7's three at c
    assert float(rows["GP (m)"]) > 0


def test_both_settings_of_a_pp_ndh_split(built):
    """--results-free on PP-NDH: the per-free episode of 108000 is its original planner path
    a-b-c-d, walked in full there (GP 3 m, from 3 m to 0); per-based the same walk is refused
    at a-b and scores as the stop (GP 0)."""
    from pp_r2r.results.runs import evaluate_settings

    conn, directory = built
    entries = orjson.loads((directory / "val_seen.json").read_bytes())
    walk = {e["inst_idx"]: e["original_planner_path"] for e in entries}
    preds = [{"inst_idx": i, "trajectory": _traj(*w)} for i, w in walk.items()]
    both = evaluate_settings(directory, "val_seen", preds, preds, connectivity=conn)
    records = {(r["setting"], r["path_id"]): r for r in both.episodes}
    assert records["per-free", EP]["goal_progress"] == pytest.approx(3.0)
    assert records["per-based", EP]["goal_progress"] == pytest.approx(0.0)
    assert records["per-based", EP]["refused_moves"] == 1
    assert records["per-free", EP]["success"] and not records["per-based", EP]["success"]
    assert set(both.summary["per-free"]["ndh"]) == set(both.summary["per-based"]["ndh"])
