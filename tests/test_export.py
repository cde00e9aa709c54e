"""``pp-r2r export``: R2R-UNO's block files, the ``_enc`` files of HAMT and DUET, and the
Parquet release with its dataset card."""

from __future__ import annotations

from pathlib import Path

import networkx as nx
import orjson
import pytest
from click.testing import CliRunner

from conftest import HOUSE, HOUSE_EDGES, house_entry, sources, write_json, write_scan
from pp_r2r.builder import build_dataset
from pp_r2r.cli import cli
from pp_r2r.errors import InputError
from pp_r2r.export import export, r2r_uno_blocks
from pp_r2r.io.connectivity import ConnectivityStore


def _read(path: Path):
    return orjson.loads(path.read_bytes())


def uno_episodes(block_file: Path, r2r_items: list, block_num: int) -> list[dict]:
    """The episodes R2R-UNO's DUET fork makes, as its README and ``dyenv.py`` describe them:
    per R2R item (one per instruction, ``instr_id`` ``{path_id}_{j}``) an unobstructed copy,
    then for each ``i`` in ``1..block_num`` every candidate of ``block_{i}_edge_list.json``
    under ``[scan][str(path_id)]``: ``[block edges, path, original_path, detailed_path]``."""
    blocks = {i: _read(block_file.parent / f"block_{i}_edge_list.json")
              for i in range(1, block_num + 1)}
    out = []
    for item in r2r_items:
        for j, _ in enumerate(item["instructions"]):
            iid = f"{item['path_id']}_{j}"
            out.append({"instr_id": iid + "_0_0", "scan": item["scan"], "block": None,
                        "path": item["path"], "detailed_path": item["path"]})
            for i in range(1, block_num + 1):
                cands = blocks[i].get(item["scan"], {}).get(str(item["path_id"]), [])
                for n, cand in enumerate(cands):
                    out.append({"instr_id": f"{iid}_{i}_{n}", "scan": item["scan"],
                                "block": tuple(tuple(e) for e in cand[0]), "path": cand[1],
                                "original_path": cand[2], "detailed_path": cand[3],
                                "r2r_path": item["path"]})
    return out


@pytest.fixture(scope="module")
def real_val(real_data, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("export")
    files = [real_data / "R2R" / f"R2R_{s}.json" for s in ("val_seen", "val_unseen")]
    ds = build_dataset(real_data / "connectivity", sources(files), tmp / "out",
                       radius="none").directory
    return tmp, ds, files


@pytest.mark.realdata
def test_r2r_uno_loader_reads_the_real_val_splits(real_data, real_val):
    tmp, ds, files = real_val
    result = export(ds, "r2r-uno", tmp / "uno")
    block = tmp / "uno" / "block_1_edge_list.json"
    assert result.files == [block]
    store = ConnectivityStore(real_data / "connectivity")
    for r2r_file in files:
        split = r2r_file.name
        pp = _read(ds / split)
        r2r = _read(r2r_file)
        episodes = uno_episodes(block, r2r, block_num=1)
        blocked = [e for e in episodes if e["block"] is not None]
        # every PP-R2R instruction, once; the R2R ones as the unobstructed copies
        assert len(blocked) == sum(len(e["instructions"]) for e in pp)
        assert len(episodes) - len(blocked) == sum(len(e["instructions"]) for e in r2r)
        assert len({e["instr_id"] for e in episodes}) == len(episodes)
        for e in blocked:
            G = store.graph(e["scan"]).copy()
            for u, v in e["block"]:
                G.remove_edge(u, v)  # what its generate_shortest_distance.py does
            assert nx.is_path(G, e["detailed_path"])
            assert e["original_path"] == e["r2r_path"]
            assert e["detailed_path"][0] == e["r2r_path"][0]
            assert e["detailed_path"][-1] == e["r2r_path"][-1]
            steps = list(zip(e["r2r_path"], e["r2r_path"][1:]))
            assert all((u, v) in steps for u, v in e["block"])
    assert export(ds, "r2r-uno", tmp / "uno2").files[0].read_bytes() == block.read_bytes()


@pytest.mark.realdata
def test_r2r_enc_carries_the_encodings_of_the_original(real_val):
    tmp, ds, files = real_val
    r2r = _read(files[1])
    enc = [dict(e, instr_encodings=[[101, e["path_id"] % 997, k, 102]
                                    for k, _ in enumerate(e["instructions"])]) for e in r2r]
    enc_file = write_json(tmp / "anno" / "R2R_val_unseen_enc.json", enc)
    with pytest.raises(InputError, match=r"split val_seen has no --enc file "
                                         r"\(R2R_val_seen_enc.json\) - give it, or choose"):
        export(ds, "r2r-enc", tmp / "hamt", enc=[enc_file])  # val_seen too, by default
    assert not (tmp / "hamt").exists()
    result = export(ds, "r2r-enc", tmp / "hamt", splits=["val_unseen"], enc=[enc_file])
    out = _read(tmp / "hamt" / "R2R_val_unseen_enc.json")
    assert result.counts == {"R2R_val_unseen_enc.json": len(out)}
    assert [e["path_id"] for e in out] == [e["path_id"] for e in _read(ds / "R2R_val_unseen.json")]
    originals = {e["path_id"]: e for e in enc}
    for e in out:  # as HAMT's construct_instrs reads it: one encoding per instruction
        assert len(e["instr_encodings"]) == len(e["instructions"])
        assert e["instr_encodings"] == originals[e["original_path_id"]]["instr_encodings"]


@pytest.fixture
def house_k2(tmp_path):
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    split = write_json(tmp_path / "R2R_val_seen.json",
                       [house_entry(1, ["a", "b", "c", "g"]), house_entry(7, ["e", "f", "g"])])
    one = build_dataset(conn, sources([split]), tmp_path / "k1", radius="none").directory
    two = build_dataset(conn, sources([split]), tmp_path / "k2", radius="none",
                        deletions=2).directory
    return tmp_path, split, one, two


def test_r2r_uno_file_is_named_by_the_number_of_deleted_edges(house_k2):
    tmp, split, one, two = house_k2
    for ds, k in ((one, 1), (two, 2)):
        export(ds, "r2r-uno", tmp / "uno")
        blocks = _read(tmp / "uno" / f"block_{k}_edge_list.json")
        assert {len(c[0]) for paths in blocks["house"].values() for cands in [paths]
                for c in cands} == {k}
    episodes = uno_episodes(tmp / "uno" / "block_2_edge_list.json", _read(split), block_num=2)
    pp2 = _read(two / "R2R_val_seen.json")
    assert sum(e["block"] is not None and len(e["block"]) == 2 for e in episodes) == \
        3 * len(pp2)


def test_r2r_uno_rejects_plain_r2r_entries():
    with pytest.raises(Exception, match=r"x.json: entry 0 \(path_id 3\): field 'perturbation' "
                                        r"missing - export --to r2r-uno takes a PP-R2R dataset"):
        r2r_uno_blocks([{"path_id": 3, "scan": "s", "path": ["a"]}], Path("x.json"))


def test_cli_export_and_its_errors(house_k2):
    tmp, split, one, _ = house_k2
    runner = CliRunner()
    out = tmp / "cli"
    ok = runner.invoke(cli, ["export", str(one), "--to", "r2r-uno", "--out", str(out)])
    assert ok.exit_code == 0, ok.output
    n = sum(len(c) for c in _read(out / "block_1_edge_list.json")["house"].values())
    assert ok.stderr == f"wrote {out / 'block_1_edge_list.json'} ({n} entries)\n"
    again = runner.invoke(cli, ["export", str(one), "--to", "r2r-uno", "--out", str(out)])
    assert again.exit_code == 1
    assert again.stderr == (f"Error: {out / 'block_1_edge_list.json'} exists - pass --force to "
                            "replace it\n")
    forced = runner.invoke(cli, ["export", str(one), "--to", "r2r-uno", "--out", str(out),
                                 "--force", "--quiet"])
    assert (forced.exit_code, forced.stderr) == (0, "")
    usage = runner.invoke(cli, ["export", str(one), "--to", "r2r-enc", "--out", str(out)])
    assert usage.exit_code == 2
    assert usage.stderr.endswith("Error: Missing option '--enc' (needed with --to r2r-enc).\n")
    enc = write_json(tmp / "R2R_val_seen_enc.json", [{"path_id": 7, "instructions": ["go"]}])
    bad = runner.invoke(cli, ["export", str(one), "--to", "r2r-enc", "--out", str(out),
                              "--enc", str(enc)])
    assert bad.exit_code == 1
    assert bad.stderr == (f"Error: {enc}: entry 0 (path_id 7): fields 'path_id' and "
                          "'instr_encodings' needed - is this an R2R_{split}_enc.json?\n")
    enc = write_json(tmp / "R2R_val_seen_enc.json",
                     [{"path_id": 7, "instructions": ["go"], "instr_encodings": [[1]]}])
    first = _read(one / "R2R_val_seen.json")[0]
    missing = runner.invoke(cli, ["export", str(one), "--to", "r2r-enc", "--out", str(out),
                                  "--enc", str(enc)])
    assert missing.exit_code == 1
    assert missing.stderr == (
        f"Error: {one / 'R2R_val_seen.json'}: entry 0 (path_id {first['path_id']}): field "
        f"'original_path_id': {first['original_path_id']} is not a path_id of {enc} - give the "
        "_enc file of the same split\n")


@pytest.fixture
def house_two_splits(tmp_path):
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    train = write_json(tmp_path / "R2R_train.json", [house_entry(1, ["a", "b", "c", "g"])])
    val = write_json(tmp_path / "R2R_val_seen.json", [house_entry(7, ["e", "f", "g"])])
    ds = build_dataset(conn, sources([train, val]), tmp_path / "out", radius="none").directory
    encs = {}
    for name, path_id in (("train", 1), ("val_seen", 7)):
        encs[name] = write_json(tmp_path / "anno" / f"R2R_{name}_enc.json", [
            {"path_id": path_id, "instructions": ["go", "walk", "move"],
             "instr_encodings": [[101, k, 102] for k in range(3)]}])
    return tmp_path, ds, encs


def test_r2r_enc_refuses_a_split_without_its_enc_file(house_two_splits):
    """Every split written has its _enc file, and every _enc file is written: none is skipped
    without a word (B6)."""
    tmp, ds, encs = house_two_splits
    runner = CliRunner()
    out = tmp / "hamt"
    r = runner.invoke(cli, ["export", str(ds), "--to", "r2r-enc", "--out", str(out),
                            "--enc", str(encs["val_seen"])])
    assert r.exit_code == 1 and not out.exists()
    assert r.stderr == (f"Error: {ds / 'manifest.json'}: split train has no --enc file "
                        "(R2R_train_enc.json) - give it, or choose the splits to write with "
                        "--split\n")
    r = runner.invoke(cli, ["export", str(ds), "--to", "r2r-enc", "--out", str(out),
                            "--split", "train", "--enc", str(encs["val_seen"]),
                            "--enc", str(encs["train"])])
    assert r.exit_code == 1 and not out.exists()
    assert r.stderr == (f"Error: {encs['val_seen']}: an _enc file of split val_seen, which "
                        "--split leaves out - add --split val_seen\n")
    r = runner.invoke(cli, ["export", str(ds), "--to", "r2r-enc", "--out", str(out),
                            "--split", "val_seen", "--enc", str(encs["val_seen"])])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == ["R2R_val_seen_enc.json"]
    r = runner.invoke(cli, ["export", str(ds), "--to", "r2r-enc", "--out", str(tmp / "all"),
                            "--enc", str(encs["val_seen"]), "--enc", str(encs["train"])])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in (tmp / "all").iterdir()) == [
        "R2R_train_enc.json", "R2R_val_seen_enc.json"]
