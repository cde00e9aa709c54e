"""Inputs from other VLN repositories: containers (JSON, JSON Lines, gzip) and field layouts."""

from __future__ import annotations

import gzip
import os
import random

import orjson
import pytest
from click.testing import CliRunner

import pp_r2r.builder.pool
from pp_r2r.builder import build_dataset
from pp_r2r.core.ids import episode_id
from pp_r2r.cli import cli
from pp_r2r.io.annotations import parse_annotation_arg
from pp_r2r.io.jsonio import read_entries
from pp_r2r.core.perturb import Perturber
from pp_r2r.errors import AnnotationError, InputError

from conftest import HOUSE, HOUSE_EDGES, write_scan

PATHS = [["a", "b", "c", "d"], ["e", "f", "g"], ["f", "b", "c"]]  # 2 + 2 + 2 episodes


def r2r(i, path):
    return {"distance": float(len(path) - 1), "scan": "house", "path_id": i, "path": path,
            "heading": 0.5, "instructions": [f"walk {i}", f"go {i}"]}


LAYOUTS = {
    # Fine-Grained R2R: sub-instructions as a string, chunk views per instruction
    "fgr2r": lambda i, p: dict(r2r(i, p), new_instructions="[[['walk', 'out']], [['go']]]",
                               chunk_view=[[[1, 2], [2, 3]], [[1, 3]]]),
    # R4R: joined paths with their own bookkeeping fields
    "r4r": lambda i, p: dict(r2r(i, p), instruction_ids=[i * 10, i * 10 + 1],
                             num_paths_joined=2),
    # REVERIE: a string id "<path_id>_<objId>" next to the integer path_id
    "reverie": lambda i, p: dict(r2r(i, p), id=f"{i}_{40 + i}", objId=40 + i, ix=i,
                                 instructions_l=["x"]),
    # speaker-follower augmentation: one generated instruction per path
    "speaker": lambda i, p: {"scan": "house", "path_id": 900000 + i, "path": p,
                             "heading": 1.0, "instructions": [f"aug {i}"]},
    # EnvDrop augmentation: empty instruction strings are kept
    "envdrop": lambda i, p: dict(r2r(i, p), instructions=[""]),
}


@pytest.fixture
def conn(tmp_path):
    return write_scan(tmp_path / "connectivity", "house", HOUSE, HOUSE_EDGES).parent


def write(path, entries):
    data = b"".join(orjson.dumps(e) + b"\n" for e in entries) if ".jsonl" in path.name \
        else orjson.dumps(entries)
    path.write_bytes(gzip.compress(data) if path.name.endswith(".gz") else data)
    return path


def build(conn, files, out, **kw):
    kw.setdefault("radius", "none")
    return build_dataset(conn, [parse_annotation_arg(str(f)) for f in files], out, **kw)


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
@pytest.mark.parametrize("container", ["json", "jsonl", "json.gz", "jsonl.gz"])
def test_layouts_and_containers(layout, container, conn, tmp_path):
    entries = [LAYOUTS[layout](i + 1, p) for i, p in enumerate(PATHS)]
    id_field = "id" if layout == "reverie" else "path_id"
    f = write(tmp_path / f"{layout}_val_seen.{container}", entries)
    result = build(conn, [f], tmp_path / "out", id_field=id_field)
    out = result.directory / f.name
    assert out.exists()  # same name, so the same container
    raw = out.read_bytes()
    if container.endswith(".gz"):
        assert raw[:2] == b"\x1f\x8b"
        raw = gzip.decompress(raw)
    if container.startswith("jsonl"):
        assert raw.count(b"\n") == 6 and all(orjson.loads(x) for x in raw.splitlines())
    else:
        assert isinstance(orjson.loads(raw), list)
    got = read_entries(out)
    assert len(got) == 6
    for e in got:
        source = next(x for x in entries if x["path"] == e["original_path"])
        # every input field survives unchanged, except path, distance and the ids
        changed = {"path", "distance", id_field, "path_id"}
        assert {k: v for k, v in e.items() if k in source and k not in changed} == {
            k: v for k, v in source.items() if k not in changed}
        assert e["original_path_id"] == source["path_id"]
    ids = [e[id_field] for e in got]
    assert len(set(ids)) == len(ids)
    manifest = result.manifest["splits"][0]
    assert manifest["format"] == ("jsonl" if container.startswith("jsonl") else "json")
    assert manifest["compression"] == ("gzip" if container.endswith(".gz") else None)


def test_string_ids(conn, tmp_path):
    entries = [LAYOUTS["reverie"](i + 1, p) for i, p in enumerate(PATHS)]
    f = write(tmp_path / "REVERIE_val_seen.json", entries)
    got = read_entries(build(conn, [f], tmp_path / "out", id_field="id").directory / f.name)
    first = got[0]
    assert first["id"] == "1_41-p0" and first["original_id"] == "1_41"
    assert first["path_id"] == episode_id(1, 0)  # the integer path id changes with the path
    assert first["original_path_id"] == 1


def test_new_string_id_equal_to_an_input_id_is_an_error(conn, tmp_path):
    entries = [dict(r2r(1, PATHS[0]), id="x"), dict(r2r(2, PATHS[1]), id="x-p0")]
    f = write(tmp_path / "R2R_train.json", entries)
    r = CliRunner().invoke(cli, ["build", "--connectivity", str(conn), str(f), "--out",
                                 str(tmp_path / "out"), "--radius", "none", "--id-field", "id"])
    assert r.exit_code == 1
    assert "new id 'x-p0' equals an input id" in r.stderr
    assert not (tmp_path / "out").exists()


def test_missing_id_field(conn, tmp_path):
    f = write(tmp_path / "R2R_train.json", [r2r(1, PATHS[0])])
    r = CliRunner().invoke(cli, ["build", "--connectivity", str(conn), str(f), "--out",
                                 str(tmp_path / "out"), "--id-field", "instr_id"])
    assert r.exit_code == 1
    assert r.stderr == (f"Error: {f}: entry 0: field 'instr_id' is missing or not an integer or "
                        "string id\n")


def test_bad_jsonl_line_is_named(conn, tmp_path):
    f = tmp_path / "rxr_val_seen.jsonl"
    f.write_bytes(orjson.dumps(r2r(1, PATHS[0])) + b"\n{oops\n")
    r = CliRunner().invoke(cli, ["build", "--connectivity", str(conn), str(f), "--out",
                                 str(tmp_path / "out")])
    assert r.exit_code == 1 and f"{f}: line 2: not valid JSON" in r.stderr


def rxr_lines(r2r_entries):
    """RxR guides made from R2R entries: one line per instruction, sharing path_id."""
    lines = []
    for e in r2r_entries:
        for k, text in enumerate(e["instructions"]):
            lines.append({"instruction_id": e["path_id"] * 10 + k, "path_id": e["path_id"],
                          "annotator_id": k, "language": "en-US", "instruction": text,
                          "scan": e["scan"], "path": e["path"], "heading": e["heading"],
                          "timed_instruction": [{"word": "go", "start_time": 0.5}]})
    return lines


def test_rxr_shared_paths_are_perturbed_once(conn, tmp_path, monkeypatch):
    lines = rxr_lines([r2r(i + 1, p) for i, p in enumerate(PATHS)])
    f = write(tmp_path / "rxr_val_seen_guide.jsonl.gz", lines)
    calls = []
    outcome = Perturber.outcome
    monkeypatch.setattr(Perturber, "outcome", lambda self, path, *a: calls.append(tuple(path))
                        or outcome(self, path, *a))
    result = build(conn, [f], tmp_path / "out", id_field="instruction_id")
    assert sorted(calls) == sorted(tuple(p) for p in PATHS)  # once per path, not per line
    got = read_entries(result.directory / f.name)
    assert len(got) == 2 * 6  # two instructions for each of the 6 episodes
    assert len({e["instruction_id"] for e in got}) == 12
    # lines of one path keep one (new) path_id per step
    assert len({(e["path_id"], e["perturbation"]["step"]) for e in got}) == 6
    assert {e["original_instruction_id"] for e in got} == {x["instruction_id"] for x in lines}


def test_ids_do_not_depend_on_entry_order(conn, tmp_path):
    entries = [r2r(i + 1, p) for i, p in enumerate(PATHS)]
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    fa = write(tmp_path / "a" / "R2R_train.json", entries)
    fb = write(tmp_path / "b" / "R2R_train.json", entries[::-1])
    a = read_entries(build(conn, [fa], tmp_path / "oa").directory / fa.name)
    b = read_entries(build(conn, [fb], tmp_path / "ob").directory / fb.name)
    assert [e["path_id"] for e in a] != [e["path_id"] for e in b]  # the order follows the input
    assert sorted(a, key=lambda e: e["path_id"]) == sorted(b, key=lambda e: e["path_id"])


@pytest.mark.parametrize("workers", [2, 3])
def test_workers_give_identical_bytes(conn, tmp_path, workers, monkeypatch):
    monkeypatch.setattr("pp_r2r.builder.pool.CHUNK", 7)  # many chunks from few entries
    rnd = random.Random(0)
    entries = [r2r(i, rnd.choice(PATHS)) for i in range(1, 60)]
    f = write(tmp_path / "R2R_train.jsonl.gz", entries)
    one = build(conn, [f], tmp_path / "one", workers=1).directory
    many = build(conn, [f], tmp_path / "many", workers=workers).directory
    for rel in ("R2R_train.jsonl.gz", "deletable_edges/R2R_train.json", "manifest.json"):
        assert (one / rel).read_bytes() == (many / rel).read_bytes()


@pytest.fixture
def three_scans(tmp_path):
    """The house under three scan names, so that workers own different scans."""
    for scan in ("house", "hut", "barn"):
        write_scan(tmp_path / "connectivity", scan, HOUSE, HOUSE_EDGES)
    return tmp_path / "connectivity"


@pytest.mark.parametrize("container", ["json", "jsonl.gz"])
def test_scans_split_between_workers_give_identical_bytes(three_scans, tmp_path, monkeypatch,
                                                           container):
    monkeypatch.setattr("pp_r2r.builder.pool.CHUNK", 6)
    rnd = random.Random(1)
    entries = [dict(r2r(i, rnd.choice(PATHS + [["d", "t"], ["a"]])),
                    scan=rnd.choice(["house", "hut", "barn"])) for i in range(1, 50)]
    f = write(tmp_path / f"R2R_train.{container}", entries)
    outs = [build(three_scans, [f], tmp_path / f"w{w}", workers=w).directory
            for w in (1, 2, 3, "auto")]
    for rel in (f.name, "deletable_edges/R2R_train.json", "manifest.json"):
        assert len({(o / rel).read_bytes() for o in outs}) == 1


def test_auto_workers_one_per_core_for_large_inputs(tmp_path, monkeypatch):
    from pp_r2r.builder import pool

    small = write(tmp_path / "R2R_val_seen.json", [r2r(1, PATHS[0])])
    monkeypatch.setattr(pool.os, "sched_getaffinity", lambda pid: set(range(12)),
                        raising=False)
    assert pool.auto_workers([small]) == 1  # too small to pay for processes
    monkeypatch.setattr(pool, "AUTO_MIN_BYTES", small.stat().st_size)
    assert pool.auto_workers([small]) == 8  # one per core, at most 8
    monkeypatch.setattr(pool.os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    assert pool.auto_workers([small]) == 2


def test_router_gives_each_scan_to_one_worker_balancing_the_work():
    from pp_r2r.builder.pool import _Router

    router = _Router(2)
    # (scan, work) of a chunk's entries; its scans by decreasing work: a (8), b (4), c (3), d (1)
    assert router.route([("c", 3), ("a", 4), ("b", 4), ("a", 4), ("d", 1)]) == [1, 0, 1, 0, 1]
    assert router.load == [8, 8]
    assert router.route([("e", 1), ("a", 5)]) == [0, 0]  # e to the least loaded worker (the
    assert router.load == [14, 8]                          # first of equals); a stays with its


def test_router_counts_the_reading_of_a_scans_file_once():
    from pp_r2r.builder.pool import _Router

    sizes = {"big": 7000, "small": 700}
    router = _Router(2, lambda scan: sizes.get(scan, 0))
    # in units of 700 bytes: big 10 + 1 entry, small 1 + 2 entries; big first, to worker 0
    assert router.route([("small", 1), ("big", 1), ("small", 1)], unit=700) == [1, 0, 1]
    assert router.load == [11, 3]
    # a scan seen before costs only its entries; one without a file, its entries
    assert router.route([("big", 1), ("new", 1)], unit=700) == [0, 1]
    assert router.load == [12, 4]


def test_json_lines_are_routed_by_the_scan_key_unparsed():
    from pp_r2r.builder.pool import _scan_of

    assert _scan_of(b'{"path_id": 1, "scan": "17DRP5sb8fy", "path": []}') == ("17DRP5sb8fy", 1)
    assert _scan_of(b'{"scan" :  "hut"}') == ("hut", 1)
    assert _scan_of(b'{"scan": 7}') == (None, 1)  # wrong: its worker will say so
    assert _scan_of(b'{"path": ["scan"]}') == (None, 1)  # a value, not a key


@pytest.mark.slow  # make test-fast leaves it out
@pytest.mark.parametrize("workers", [1, 2])
def test_first_wrong_entry_in_input_order_is_the_error(three_scans, tmp_path, monkeypatch,
                                                       workers):
    """Entries of different scans go to different workers, but the error is that of the
    first wrong entry, whatever its worker: a walk that leaves the graph in one scan, before
    another in a scan of another worker; a walk that leaves the graph before a malformed entry
    of a later chunk (the entries of a chunk are checked for structure before any is
    perturbed)."""
    monkeypatch.setattr("pp_r2r.builder.pool.CHUNK", 4)
    entries = [dict(r2r(i, ["a", "b", "c"]), scan=s) for i, s in
               enumerate(["house", "hut", "barn", "house", "hut", "barn", "house", "hut"], 1)]
    entries[3]["path"] = ["a", "c"]  # house (the first worker's): not neighbours
    entries[1]["path"] = ["a", "zz"]  # hut (the second worker's): no such viewpoint
    entries[6]["scan"] = 7  # a malformed entry in the second chunk
    f = tmp_path / "R2R_train.json"
    expected = [
        (1, "entry 1 (path_id 2): field 'path[1]': zz is not a viewpoint of scan hut"),
        (3, "entry 3 (path_id 4): field 'path[1]': c is not a navigable neighbour of a in "
            "scan house"),
        (None, "entry 6 (path_id 7): field 'scan' is missing or not a string"),
    ]
    for then_fix, message in expected:
        write(f, entries)
        with pytest.raises(AnnotationError) as info:
            build(three_scans, [f], tmp_path / "out", workers=workers)
        assert str(info.value) == f"{f}: {message}"
        if then_fix is not None:
            entries[then_fix]["path"] = ["a", "b"]
    # JSON Lines: lines that do not parse, in the parts of two workers, before a bad walk
    lines = [orjson.dumps(e) for e in entries]
    lines[0] = orjson.dumps(dict(entries[0], path=["a", "c"]))
    lines[3], lines[1] = lines[3][:-2], lines[1][:-2]  # house's and hut's entries, cut short
    g = tmp_path / "R2R_val.jsonl"
    g.write_bytes(b"\n".join(lines) + b"\n")
    with pytest.raises(InputError, match=r"R2R_val.jsonl: line 2: not valid JSON"):
        build(three_scans, [g], tmp_path / "out", workers=workers)


def test_workers_hand_chunks_over_files_in_the_temporary_folder(conn, tmp_path, monkeypatch):
    """Workers leave each chunk's bytes in a file under the dataset's temporary folder, which
    the main process reads and deletes; the folder is gone from the finished dataset."""
    monkeypatch.setattr("pp_r2r.builder.pool.CHUNK", 5)
    seen = []
    real = pp_r2r.builder.pool.unspill

    def watched(chunk):
        path = chunk.spill[0]
        seen.append((path, os.path.getsize(path)))
        out = real(chunk)
        assert not os.path.exists(path)  # deleted once read
        return out
    monkeypatch.setattr("pp_r2r.builder.pool.unspill", watched)
    entries = [r2r(i, PATHS[i % len(PATHS)]) for i in range(1, 40)]
    f = write(tmp_path / "R2R_train.json", entries)
    one = build(conn, [f], tmp_path / "one", workers=1).directory
    two = build(conn, [f], tmp_path / "two", workers=2).directory
    for rel in ("R2R_train.json", "deletable_edges/R2R_train.json", "manifest.json"):
        assert (one / rel).read_bytes() == (two / rel).read_bytes()
    assert len(seen) == 8 and all(size > 0 for _, size in seen)  # 39 entries, 5 a chunk
    assert all(f"{os.sep}.chunks{os.sep}" in path and ".incomplete" in path for path, _ in seen)
    assert sorted(p.name for p in two.iterdir()) == sorted(p.name for p in one.iterdir())


def test_real_rxr_style_guides_match_r2r(real_data, tmp_path):
    """RxR-style JSONL.gz made from the real val splits gives the R2R files' perturbations."""
    r2r_files = [real_data / "R2R" / f"R2R_{s}.json" for s in ("val_seen", "val_unseen")]
    rxr_files = []
    for f in r2r_files:
        lines = rxr_lines(orjson.loads(f.read_bytes()))
        rxr_files.append(write(tmp_path / f.name.replace("R2R_", "rxr_").replace(".json", "_guide.jsonl.gz"), lines))
    a = build(real_data / "connectivity", r2r_files, tmp_path / "r2r", radius="mean")
    b = build(real_data / "connectivity", rxr_files, tmp_path / "rxr", radius="mean",
              id_field="instruction_id", workers=2)

    def key(e):
        p = e["perturbation"]
        return e["original_path_id"], p["step"], tuple(e["path"]), e["distance"], p["rejoin_node"]

    for fa, fb in zip(r2r_files, rxr_files):
        ea = read_entries(a.directory / fa.name)
        eb = read_entries(b.directory / fb.name)
        assert {key(e) for e in ea} == {key(e) for e in eb}
        assert len(eb) == sum(len(e["instructions"]) for e in ea)
    # counts are per input entry: one RxR line per R2R instruction
    for sa, sb in zip(a.manifest["splits"], b.manifest["splits"]):
        assert sb["num_examples"] == sa["num_instructions"]


@pytest.mark.parametrize("layout, id_field", [("reverie", "id"), ("rxr", "instruction_id")])
def test_other_id_fields_validate_clean(layout, id_field, conn, tmp_path):
    from pp_r2r.validate import validate_dataset

    if layout == "rxr":
        entries = rxr_lines([r2r(i + 1, p) for i, p in enumerate(PATHS)])
        f = write(tmp_path / "rxr_val_seen_guide.jsonl.gz", entries)
    else:
        entries = [LAYOUTS[layout](i + 1, p) for i, p in enumerate(PATHS)]
        f = write(tmp_path / "REVERIE_val_seen.json", entries)
    result = build(conn, [f], tmp_path / "out", id_field=id_field, radius=1.5)
    report = validate_dataset(result.directory, connectivity=conn)
    assert report.valid, report.problems


@pytest.mark.parametrize("suffix", [".json", ".jsonl"])
def test_first_entry_beyond_the_first_read(tmp_path, suffix):
    """The format is told by the first entry, read from the file's head a little at a time:
    an entry larger than the first read is still found, and one beyond the limit is not."""
    from pp_r2r.io.annotations import first_entry

    big = {"scan": "s", "path": ["a"], "instructions": ["x" * 200_000]}
    path = tmp_path / f"big{suffix}"
    body = orjson.dumps(big) + b"\n" + orjson.dumps({"scan": "t"}) + b"\n"
    path.write_bytes(body if suffix == ".jsonl" else b"[" + body.replace(b"\n", b",", 1)[:-1] + b"]")
    assert first_entry(path) == big
    assert first_entry(path, limit=100_000) is None
