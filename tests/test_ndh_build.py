"""PP-NDH: ``build`` on CVDN's NDH entries (see pp_r2r.core.ndh), on the hand-drawn house."""

from __future__ import annotations

import orjson
import pytest
from click.testing import CliRunner

from conftest import HOUSE, HOUSE_EDGES, sources, write_json, write_scan
from pp_r2r.builder import build_dataset
from pp_r2r.cli import cli
from pp_r2r.core.ndh import as_r2r, cut_field, is_ndh, trusted_field
from pp_r2r.errors import AnnotationError, InputError


def ndh_entry(inst_idx: int, planner: list[str], player: list[str], **extra) -> dict:
    entry = {"inst_idx": inst_idx, "scan": "house", "game_idx": 5, "target": "towel",
             "start_pano": {"heading": 0.5, "elevation": 0.0, "pano": planner[0]},
             "dialog_history": [{"nav_idx": 0, "role": "navigator", "message": "where?"}],
             "nav_history": [planner[0]], "nav_camera": [], "end_panos": ["d", "t"],
             "planner_path": planner, "player_path": player}
    entry.update(extra)
    return entry


@pytest.fixture
def ndh_inputs(tmp_path):
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    val = write_json(tmp_path / "val_seen.json", [
        # planner a-b-c-d: steps 0 and 1 deletable, (c, d) a bridge; the player passes d
        ndh_entry(108, ["a", "b", "c", "d"], ["a", "e", "f", "b", "c", "d", "c"]),
        # the player never reaches the planner's goal c: trusted_path is the planner's
        ndh_entry(7, ["e", "f", "g", "c"], ["e", "f", "b", "f"]),
    ])
    return conn, val


def _build(conn, files, out, **kw):
    return build_dataset(conn, sources(files), out, radius="none", **kw)


def _entries(result, name="val_seen.json"):
    return orjson.loads((result.directory / name).read_bytes())


def test_planner_path_episodes_replace_the_field_and_keep_the_rest(ndh_inputs, tmp_path):
    conn, val = ndh_inputs
    result = _build(conn, [val], tmp_path / "out")
    inputs = orjson.loads(val.read_bytes())
    out = _entries(result)
    # 108: steps 0 (a-b) and 1 (b-c); 7: e-f, f-g and g-c all lie on cycles
    assert [e["inst_idx"] for e in out] == [10**12 + 108_000, 10**12 + 108_001,
                                           10**12 + 7_000, 10**12 + 7_001, 10**12 + 7_002]
    first = out[0]
    assert first["planner_path"] == ["a", "e", "f", "b", "c", "d"]  # a-b cut: round by e, f
    assert first["original_planner_path"] == ["a", "b", "c", "d"]
    assert first["original_inst_idx"] == 108
    assert first["distance"] == 5.0 and first["original_distance"] == 3.0
    assert first["perturbation"]["deleted_edge"] == ["a", "b"]
    assert "path" not in first and "original_path_id" not in first
    assert "original_player_path" not in first
    for key, value in inputs[0].items():  # every other field passes through
        if key not in ("inst_idx", "planner_path"):
            assert first[key] == value
    assert result.manifest["config"]["format"] == "ndh"
    assert result.manifest["config"]["path_field"] == "planner_path"
    assert result.manifest["config"]["id_field"] == "inst_idx"
    assert cut_field(first) == "planner_path" and is_ndh(first)


def test_player_path_walks_that_revisit_are_cut_as_r2r_paths(ndh_inputs, tmp_path):
    conn, val = ndh_inputs
    result = _build(conn, [val], tmp_path / "out", path_field="player_path")
    out = _entries(result)
    table = orjson.loads((result.directory / "deletable_edges" / "val_seen.json").read_bytes())
    # 108's player walk a-e-f-b-c-d-c ends at c: steps 0-3 lie on cycles; step 4 (c-d, a
    # bridge) starts at the goal c itself, which stays reachable from there (R2R's rule);
    # step 5 (d-c) leaves d cut off from c
    assert [s["deletable"] for s in table[0]["steps"]] == [True, True, True, True, True, False]
    assert table[0]["path"] == ["a", "e", "f", "b", "c", "d", "c"]
    for e in out:
        assert cut_field(e) == "player_path"
        assert e["original_player_path"] == orjson.loads(val.read_bytes())[
            0 if e["original_inst_idx"] == 108 else 1]["player_path"]
        assert e["player_path"][0] == e["original_player_path"][0]
        assert e["player_path"][-1] == e["original_player_path"][-1]


def test_trusted_path_cuts_the_field_cvdn_trusts(ndh_inputs, tmp_path):
    conn, val = ndh_inputs
    inputs = orjson.loads(val.read_bytes())
    assert [trusted_field(e) for e in inputs] == ["player_path", "planner_path"]
    out = _entries(_build(conn, [val], tmp_path / "out", path_field="trusted_path"))
    assert {e["original_inst_idx"]: cut_field(e) for e in out} == {108: "player_path",
                                                                   7: "planner_path"}
    view = as_r2r(out[0], "trusted_path")
    assert view["path"] == out[0]["player_path"] and view["heading"] == 0.5


def test_format_is_told_by_the_fields_and_may_be_named(ndh_inputs, tmp_path):
    conn, val = ndh_inputs
    auto = _build(conn, [val], tmp_path / "a")
    named = _build(conn, [val], tmp_path / "b", format="ndh")
    assert (auto.directory / "val_seen.json").read_bytes() == \
        (named.directory / "val_seen.json").read_bytes()
    with pytest.raises(AnnotationError, match=r"field 'path' is missing or not a non-empty "
                       r"list \(this is an NDH entry: build it with --format ndh\)"):
        _build(conn, [val], tmp_path / "c", format="r2r")


def test_path_field_is_for_ndh_only_and_formats_do_not_mix(ndh_inputs, house_inputs, tmp_path):
    conn, val = ndh_inputs
    _, (train, _) = house_inputs
    with pytest.raises(InputError, match="--path-field player_path is for NDH input"):
        build_dataset(conn, sources([train]), tmp_path / "o", path_field="player_path")
    with pytest.raises(InputError, match="an NDH file, but .* is R2R-family"):
        build_dataset(conn, sources([val, train]), tmp_path / "o")
    with pytest.raises(ValueError, match="path_field must be one of"):
        build_dataset(conn, sources([val]), tmp_path / "o", path_field="path")
    assert not (tmp_path / "o").exists()


def _cli(conn, val, out, *extra):
    return CliRunner().invoke(cli, ["build", "--connectivity", str(conn), str(val), "--out",
                                    str(out), "--radius", "none", "-q", *extra])


def test_cli_errors_are_one_line_and_leave_nothing(ndh_inputs, tmp_path):
    conn, val = ndh_inputs
    out = tmp_path / "out"
    bad = write_json(tmp_path / "val_unseen.json", [
        ndh_entry(3, ["a", "b"], ["a", "b"]),
        ndh_entry(4, ["a", "b", "t"], ["a", "b"]),  # b-t is no edge
    ])
    r = _cli(conn, bad, out)
    assert r.exit_code == 1
    assert r.stderr == (f"Error: {bad}: entry 1 (inst_idx 4): field 'planner_path[2]': t is not "
                        "a navigable neighbour of b in scan house\n")
    missing = write_json(tmp_path / "val_seen.json", [{"inst_idx": 1, "scan": "house",
                                                      "end_panos": ["d"], "player_path": ["a"]}])
    r = _cli(conn, missing, out)
    assert r.exit_code == 1
    assert r.stderr == (f"Error: {missing}: entry 0 (inst_idx 1): field 'planner_path' is "
                        "missing or not a non-empty list\n")
    r = _cli(conn, val, out, "--path-field", "trusted")
    assert r.exit_code == 2 and "Invalid value for '--path-field'" in r.stderr
    assert not out.exists()


def test_an_input_that_is_already_pp_ndh_is_refused(ndh_inputs, tmp_path):
    conn, val = ndh_inputs
    built = _build(conn, [val], tmp_path / "a")
    episodes = [dict(e, inst_idx=e["original_inst_idx"] * 10 + k)
                for k, e in enumerate(_entries(built))]
    again = write_json(tmp_path / "again" / "val_seen.json", episodes)
    with pytest.raises(AnnotationError, match="field 'original_distance' is one the build adds"):
        _build(conn, [again], tmp_path / "b")


def test_a_dead_end_cut_answers_the_same_after_another_path(ndh_inputs, tmp_path):
    """A walk out of the dead end t and back (player walks revisit): cutting t-d leaves t
    alone, yet t is the goal, so the step is deletable; the answer must not depend on an
    earlier entry having cut the same edge (a resumed search once said goal_unreachable)."""
    conn, _ = ndh_inputs
    val = write_json(tmp_path / "val_unseen.json", [
        ndh_entry(1, ["t", "d"], ["t", "d", "c"]),          # cuts t-d first: t cut off
        ndh_entry(2, ["t", "d"], ["t", "d", "c", "d", "t"]),
    ])
    alone = write_json(tmp_path / "alone" / "val_unseen.json", [
        ndh_entry(2, ["t", "d"], ["t", "d", "c", "d", "t"])])
    tables = [orjson.loads((_build(conn, [f], tmp_path / n, path_field="player_path").directory
                            / "deletable_edges" / "val_unseen.json").read_bytes())[-1]
              for f, n in ((val, "a"), (alone, "b"))]
    assert tables[0]["steps"] == tables[1]["steps"]
    assert tables[0]["steps"][0]["deletable"] is True
