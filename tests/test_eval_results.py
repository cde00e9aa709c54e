"""What ``pp-r2r eval`` reports as a paper does, on a hand-drawn build: both settings with the
drop, scores by group (``--by``), a subset (``--ids``), two predictions files compared with a
paired bootstrap (``--against``), and the figure of the groups.

The house of ``conftest.py``, built with ``radius none`` from two R2R paths::

    a --- b --- c --- d --- t
    |     |     |
    e --- f --- g

* path 1 = a-b-c-d (3 m): step 0 (a, b) gives a-e-f-b-c-d (5 m); step 1 (b, c) gives
  a-b-f-g-c-d (5 m); step 2 (c, d) is a bridge.
* path 2 = e-f-g-c (3 m): step 0 (e, f) gives e-a-b-f-g-c (5 m: from e, f and c are both 3 m
  away, f is earlier); step 1 (f, g) gives e-f-b-c (3 m, no extra length); step 2 (g, c) gives
  e-f-g-f-b-c (5 m).

Every entry has three instructions. The per-based predictions: instruction 0 walks the
entry's path (success), 1 stops at the start (fails: every start is 3 m or more from its
goal), 2 walks the original path and is refused at the deleted edge, where it stops: it fails
except for path 2 step 1, refused at f, 2 m from c (success, TL 1 m, SPL 3/3 = 1).

SPL of the path walk is the shortest start-goal distance over its length: 5/5 for path 1's
episodes and path 2 step 1's 3/3, but 3/5 for path 2 steps 0 and 2 (e-a-b-c and e-f-b-c are
3 m). Per entry, (successes, SPL summed over its instructions):
path 1 step 0 (1, 1), step 1 (1, 1); path 2 step 0 (1, 0.6), step 1 (2, 2), step 2 (1, 0.6).
"""

from __future__ import annotations

import numpy as np
import orjson
import pytest

from conftest import HOUSE, HOUSE_EDGES, house_entry, write_json, write_scan
from pp_r2r.builder import build_dataset
from pp_r2r.errors import EvalError, InputError
from pp_r2r.evaluate import evaluate
from pp_r2r.io.annotations import parse_annotation_arg
from pp_r2r.results.compare import bootstrap_interval, paired_comparison
from pp_r2r.results.groups import detour_bin, third
from pp_r2r.results.runs import compare_results, evaluate_settings
from test_eval import steps

SUCCESSES = {(1, 0): 1, (1, 1): 1, (2, 0): 1, (2, 1): 2, (2, 2): 1}
SPL_SUMS = {(1, 0): 1.0, (1, 1): 1.0, (2, 0): 0.6, (2, 1): 2.0, (2, 2): 0.6}


@pytest.fixture
def built(tmp_path):
    """``(dataset directory, connectivity, entries by (original path id, step))``."""
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    val = write_json(tmp_path / "R2R_val_seen.json", [
        house_entry(1, ["a", "b", "c", "d"]), house_entry(2, ["e", "f", "g", "c"])])
    d = build_dataset(conn, [parse_annotation_arg(str(val))], tmp_path / "out",
                      radius="none").directory
    entries = orjson.loads((d / "R2R_val_seen.json").read_bytes())
    by = {(e["original_path_id"], e["perturbation"]["step"]): e for e in entries}
    assert by[2, 0]["path"] == ["e", "a", "b", "f", "g", "c"]
    assert by[2, 1]["path"] == ["e", "f", "b", "c"]
    assert by[2, 2]["path"] == ["e", "f", "g", "f", "b", "c"]
    return d, conn, by


def per_based(by):
    return [{"instr_id": f"{e['path_id']}_{k}", "trajectory": steps(walk)}
            for e in by.values()
            for k, walk in enumerate([e["path"], e["path"][:1], e["original_path"]])]


def per_free(by):
    """The agent without the perturbation: walks, stops, walks (SR and SPL 2/3 everywhere)."""
    return [{"instr_id": f"{e['path_id']}_{k}", "trajectory": steps(walk)}
            for e in by.values()
            for k, walk in enumerate([e["original_path"], e["path"][:1], e["original_path"]])]


def test_thirds_and_bins_by_hand():
    # 3 steps: one step a third; 4 steps: the middle steps 1 and 2 (midpoints 1.5/4, 2.5/4)
    assert [third(t, 3) for t in range(3)] == [0, 1, 2]
    assert [third(t, 4) for t in range(4)] == [0, 1, 1, 2]
    assert [third(t, 6) for t in range(6)] == [0, 0, 1, 1, 2, 2]
    assert [detour_bin(x)[1] for x in (0.0, 0.99, 1.0, 3.9, 4.0, 8.0)] == [
        "< 1 m", "< 1 m", "1-2 m", "2-4 m", "4-8 m", ">= 8 m"]


@pytest.mark.parametrize("by, expected", [
    # label: (entries (path, step), instructions, SR, SPL)
    ("cut", {"first third": ([(1, 0), (2, 0)], 6, 2 / 6, 1.6 / 6),
             "middle third": ([(1, 1), (2, 1)], 6, 3 / 6, 3.0 / 6),
             "last third": ([(2, 2)], 3, 1 / 3, 0.6 / 3)}),
    ("step", {"step 0": ([(1, 0), (2, 0)], 6, 2 / 6, 1.6 / 6),
              "step 1": ([(1, 1), (2, 1)], 6, 3 / 6, 3.0 / 6),
              "step 2": ([(2, 2)], 3, 1 / 3, 0.6 / 3)}),
    # extra length: 2 m everywhere but path 2 step 1 (3 m against 3 m)
    ("detour", {"< 1 m": ([(2, 1)], 3, 2 / 3, 2.0 / 3),
                "2-4 m": ([(1, 0), (1, 1), (2, 0), (2, 2)], 12, 4 / 12, 3.2 / 12)}),
    ("deletions", {"K 1": (list(SUCCESSES), 15, 6 / 15, 5.2 / 15)}),
    ("scan", {"house": (list(SUCCESSES), 15, 6 / 15, 5.2 / 15)}),
])
def test_groups_by_hand(built, by, expected):
    d, conn, entries = built
    s = evaluate(d, "val_seen", per_based(entries), connectivity=conn, by=by).summary
    groups = s["by"]["groups"]
    assert s["by"]["by"] == by
    assert [g["group"] for g in groups] == list(expected)
    for g in groups:
        members, n, sr, spl = expected[g["group"]]
        assert (g["num_paths"], g["num_episodes"]) == (len(members), n)
        assert g["metrics"]["SR"] == pytest.approx(100 * sr)
        assert g["metrics"]["SPL"] == pytest.approx(100 * spl)
    assert sum(g["num_episodes"] for g in groups) == s["num_episodes"] == 15


def test_grouping_leaves_the_summary_as_it_was(built):
    d, conn, entries = built
    plain = evaluate(d, "val_seen", per_based(entries), connectivity=conn).summary
    grouped = evaluate(d, "val_seen", per_based(entries), connectivity=conn, by="cut").summary
    assert {k: v for k, v in grouped.items() if k != "by"} == plain


def test_by_cut_needs_per_based_episodes(built, tmp_path):
    _, conn, _ = built
    r2r = write_json(tmp_path / "R2R_plain.json", [house_entry(1, ["a", "b", "c", "d"])])
    preds = [{"instr_id": f"1_{k}", "trajectory": steps(["a"])} for k in range(3)]
    assert evaluate(r2r, None, preds, connectivity=conn, by="scan").summary["by"]["groups"][0][
        "num_episodes"] == 3
    with pytest.raises(InputError, match=r"R2R_plain.json: entry 0 \(path_id 1\): no "
                                         r"perturbation - --by cut groups"):
        evaluate(r2r, None, preds, connectivity=conn, by="cut")


def test_both_settings_by_hand(built):
    d, conn, entries = built
    s = evaluate_settings(d, "val_seen", per_based(entries), per_free(entries),
                          connectivity=conn).summary
    free, based = s["per-free"]["metrics"], s["per-based"]["metrics"]
    assert s["per-free"]["setting"] == "per-free" and s["per-based"]["setting"] == "per-based"
    assert (s["num_paths"], s["num_episodes"]) == (5, 15)
    assert free["SR"] == pytest.approx(200 / 3) and free["SPL"] == pytest.approx(200 / 3)
    assert based["SR"] == pytest.approx(40.0) and based["SPL"] == pytest.approx(520 / 15)
    assert s["drop"]["SR"] == pytest.approx(200 / 3 - 40.0)
    assert s["drop"]["SPL"] == pytest.approx(200 / 3 - 520 / 15)
    # per-free: the original path walked is 3 m, the stop 0 m; per-based TL from the records
    assert free["TL"] == pytest.approx(2.0)
    assert s["per-free"]["invalid_moves"]["total"] == 0
    assert s["per-based"]["invalid_moves"]["refused"] == 5
    # the per-based half is what evaluate() alone gives
    alone = evaluate(d, "val_seen", per_based(entries), connectivity=conn).summary
    assert based == alone["metrics"]


def test_per_free_predictions_may_name_the_r2r_instructions(built):
    """An agent run on the R2R split names its per-free predictions 1_0, 2_1, ...: each is
    scored on every episode of its path (the same scores as named by the PP-R2R ids), and a
    prediction of a path without an episode is counted."""
    d, conn, entries = built
    originals = {e["original_path_id"]: e for e in entries.values()}
    r2r = [{"instr_id": f"{o}_{k}", "trajectory": steps(walk)}
           for o, e in originals.items()
           for k, walk in enumerate([e["original_path"], e["path"][:1], e["original_path"]])]
    r2r.append({"instr_id": "3_0", "trajectory": steps(["d"])})
    named = evaluate_settings(d, "val_seen", per_based(entries), per_free(entries),
                              connectivity=conn).summary
    s = evaluate_settings(d, "val_seen", per_based(entries), r2r, connectivity=conn).summary
    assert (s["results_free_ids"], s["results_free_not_scored"]) == ("original_path_id", 1)
    assert named["results_free_ids"] == "path_id" and "results_free_not_scored" not in named
    assert s["per-free"] == named["per-free"] and s["drop"] == named["drop"]
    with pytest.raises(EvalError, match=r"3 of 6 instructions of split val_seen have no "
                                        r"prediction: 2_0, 2_1, 2_2"):
        evaluate_settings(d, "val_seen", per_based(entries), r2r[:3], connectivity=conn)


def test_both_settings_by_cut_by_hand(built, tmp_path):
    """Per-free every group scores as the split (walk, stop, walk: SR and SPL 2/3, each
    original path the shortest); per-based as in test_groups_by_hand."""
    pytest.importorskip("matplotlib")
    from pp_r2r.results.plot import plot_groups

    d, conn, entries = built
    s = evaluate_settings(d, "val_seen", per_based(entries), per_free(entries),
                          connectivity=conn, by="cut").summary
    groups = {g["group"]: g for g in s["by"]["groups"]}
    assert list(groups) == ["first third", "middle third", "last third"]
    for name, n, sr, spl in (("first third", 6, 2 / 6, 1.6 / 6),
                             ("middle third", 6, 3 / 6, 3.0 / 6),
                             ("last third", 3, 1 / 3, 0.6 / 3)):
        g = groups[name]
        assert g["num_episodes"] == n
        assert g["per-free"]["metrics"]["SR"] == pytest.approx(200 / 3)
        assert g["per-free"]["metrics"]["SPL"] == pytest.approx(200 / 3)
        assert g["per-based"]["metrics"]["SR"] == pytest.approx(100 * sr)
        assert g["drop"]["SR"] == pytest.approx(200 / 3 - 100 * sr)
        assert g["drop"]["SPL"] == pytest.approx(200 / 3 - 100 * spl)
        assert g["per-free"]["invalid_moves"] == 0
        assert g["per-based"]["refused_moves"] == n // 3  # the original walk of each entry
    svg = plot_groups(s, "svg")
    assert b"SR per-free" in svg and b"SPL per-based" in svg


def test_both_settings_need_a_pp_r2r_split(built, tmp_path):
    _, conn, _ = built
    r2r = write_json(tmp_path / "R2R_plain.json", [house_entry(1, ["a", "b", "c", "d"])])
    preds = [{"instr_id": f"1_{k}", "trajectory": steps(["a"])} for k in range(3)]
    with pytest.raises(InputError, match="no perturbation - --results-free"):
        evaluate_settings(r2r, None, preds, preds, connectivity=conn)


def test_ids_subset_by_hand(built, tmp_path):
    d, conn, entries = built
    p10, p21 = entries[1, 0]["path_id"], entries[2, 1]["path_id"]
    ids = write_json(tmp_path / "x", None)
    ids.write_text(f"# two of them\n\n{p10}\n  {p21}_2  \nnonsense\n{p10}_7\n")
    s = evaluate(d, "val_seen", per_based(entries), connectivity=conn, ids=ids).summary
    assert s["subset"] == {
        "file": str(ids), "ids": 4, "matched": 2, "unmatched": 2,
        "unmatched_lines": [{"line": 5, "id": "nonsense"}, {"line": 6, "id": f"{p10}_7"}],
        "instructions": 4, "predictions_not_scored": 11}
    # path 1 step 0: walk (1), stop, refused (0); path 2 step 1's instruction 2: success, SPL 1
    assert (s["num_paths"], s["num_episodes"]) == (2, 4)
    assert s["metrics"]["SR"] == pytest.approx(50.0)
    assert s["metrics"]["SPL"] == pytest.approx(50.0)


def test_ids_that_match_nothing(built, tmp_path):
    d, conn, entries = built
    with pytest.raises(EvalError, match=r"none of its 2 ids is an instr_id or path_id of split "
                                        r"val_seen \(line 1: 9_0, line 2: x\)"):
        evaluate(d, "val_seen", per_based(entries), connectivity=conn, ids=["9_0", "x"])


def test_predictions_only_of_the_subset_are_enough(built):
    d, conn, entries = built
    pid = entries[2, 2]["path_id"]
    preds = [p for p in per_based(entries) if p["instr_id"].startswith(f"{pid}_")]
    s = evaluate(d, "val_seen", preds, connectivity=conn, ids=[str(pid)]).summary
    assert s["num_episodes"] == 3 and s["subset"]["predictions_not_scored"] == 0
    assert s["metrics"]["SR"] == pytest.approx(100 / 3)


def test_against_gives_the_direct_bootstrap(built):
    d, conn, entries = built
    stop = [{"instr_id": p["instr_id"], "trajectory": p["trajectory"][:1]}
            for p in per_based(entries)]
    s = compare_results(d, "val_seen", per_based(entries), stop, connectivity=conn, seed=7,
                        resamples=200).summary
    c = s["comparison"]
    # A - B on SR per instruction, in file order: 100 where A succeeds (stop never does)
    d_sr = []
    for key in entries:
        wins = [True, False, SUCCESSES[key] == 2]
        d_sr += [100.0 if w else 0.0 for w in wins]
    rng = np.random.default_rng(7)
    means = [np.mean(np.array(d_sr)[rng.integers(0, 15, size=15)]) for _ in range(200)]
    lo, hi = np.percentile(means, [2.5, 97.5])
    assert c["metrics"]["SR"]["interval"] == [pytest.approx(lo), pytest.approx(hi)]
    assert c["metrics"]["SR"]["difference"] == pytest.approx(40.0)
    assert c["metrics"]["SR"]["differ"] == pytest.approx(100 * 6 / 15)
    assert c["bootstrap"] == {"resamples": 200, "seed": 7, "level": 95.0, "method": "percentile"}
    assert lo <= 40.0 <= hi


def test_bootstrap_is_paired_and_seeded():
    # identical columns give identical intervals (the same indices for every metric)
    d = np.array([[1.0, 1.0], [0.0, 0.0], [3.0, 3.0], [2.0, 2.0]])
    a = bootstrap_interval(d, resamples=50, seed=3)
    assert a[:, 0].tolist() == a[:, 1].tolist()
    assert bootstrap_interval(d, resamples=50, seed=3).tolist() == a.tolist()
    assert bootstrap_interval(d, resamples=50, seed=4).tolist() != a.tolist()
    with pytest.raises(ValueError, match="same instructions"):
        paired_comparison([{"instr_id": "1_0"}], [{"instr_id": "1_1"}])


def test_plot_is_plain_text_and_deterministic(built, tmp_path):
    pytest.importorskip("matplotlib")
    from pp_r2r.results.plot import plot_groups, write_plot

    d, conn, entries = built
    s = evaluate(d, "val_seen", per_based(entries), connectivity=conn, by="cut").summary
    svg = plot_groups(s, "svg")
    assert svg == plot_groups(s, "svg") and b"first third" in svg and b"(n=6)" in svg
    s["by"]["groups"][0]["group"] = "$x^2$ cut"
    assert b"$x^2$ cut" in plot_groups(s, "svg")  # drawn as it is, not as mathtext
    write_plot(s, tmp_path / "f.png")
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
