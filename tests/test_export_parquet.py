"""``pp-r2r export --to parquet``: one Parquet file per split and a Hugging Face dataset card;
``pyarrow.parquet`` and ``datasets.load_dataset`` give back every field of every entry of a
real build, and the card says what the manifest says."""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import orjson
import pytest
from click.testing import CliRunner

from conftest import sources
from pp_r2r.builder import build_dataset
from pp_r2r.cli import cli
from pp_r2r.errors import AnnotationError, MissingDependency, OutputError
from pp_r2r.export import export
from pp_r2r.export.parquet import entries_table
from test_export import house_two_splits  # noqa: F401 (a fixture)

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")


def card_header(text: str) -> dict:
    yaml = pytest.importorskip("yaml")
    assert text.startswith("---\n")
    return yaml.safe_load(text.split("---\n")[1])


@pytest.fixture(scope="module")
def real_release(real_data, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("parquet")
    files = [real_data / "R2R" / "R2R_val_seen.json"]
    ds = build_dataset(real_data / "connectivity", sources(files), tmp / "out",
                       radius="none").directory
    export(ds, "parquet", tmp / "hub")
    return tmp, ds, tmp / "hub"


@pytest.mark.realdata
@pytest.mark.slow
def test_pyarrow_and_datasets_give_back_every_entry(real_release, monkeypatch):
    datasets = pytest.importorskip("datasets")
    tmp, ds, hub = real_release
    entries = orjson.loads((ds / "R2R_val_seen.json").read_bytes())
    table = pq.read_table(hub / "data" / "val_seen.parquet")
    assert table.to_pylist() == entries  # every field, every entry, in order
    assert table.schema.field("path").type == pa.list_(pa.string())
    assert table.schema.field("instructions").type == pa.list_(pa.string())
    assert table.schema.field("path_id").type == pa.int64()
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    monkeypatch.setenv("HF_HOME", str(tmp / "hf"))
    loaded = datasets.load_dataset(str(hub), cache_dir=str(tmp / "hf" / "cache"))
    assert list(loaded) == ["val_seen"]
    assert list(loaded["val_seen"]) == entries


@pytest.mark.realdata
@pytest.mark.slow
def test_the_card_says_what_the_manifest_says(real_release):
    tmp, ds, hub = real_release
    manifest = orjson.loads((ds / "manifest.json").read_bytes())
    text = (hub / "README.md").read_text()
    head = card_header(text)
    assert head["configs"] == [{"config_name": "default", "data_files": [
        {"split": "val_seen", "path": "data/val_seen.parquet"}]}]
    assert head["size_categories"] == ["1K<n<10K"]  # 1377 entries
    assert head["source_datasets"] == ["extended|R2R"]
    assert {"license", "task_categories", "pretty_name"} <= set(head)
    assert "radius none" in head["pretty_name"]
    parquet_sha = hashlib.sha256((hub / "data" / "val_seen.parquet").read_bytes()).hexdigest()
    (split,) = manifest["splits"]
    assert f"| `data/val_seen.parquet` | {split['num_examples']} | `{parquet_sha}` |" in text
    assert f"`{split['sha256']}`" in text
    for row in ("| radius (neighbour-distance rule) | none |",
                "| K (edges deleted per episode) | 1 |", "| ground-truth policy | rejoin |",
                f"| built by | pp-r2r {manifest['generator']['pp_r2r']} |",
                "| annotations | `R2R_val_seen.json`: the R2R release |"):
        assert row in text
    assert "commit 589d091b), every file as released" in text
    assert "@article{lin2023deviation" in text and "load_dataset(" in text
    # the same dataset gives the same bytes
    export(ds, "parquet", tmp / "again")
    for rel in ("README.md", "data/val_seen.parquet"):
        assert (tmp / "again" / rel).read_bytes() == (hub / rel).read_bytes()


def test_a_house_release_and_its_folder_rules(house_two_splits):  # noqa: F811
    tmp, ds, _ = house_two_splits
    runner = CliRunner()
    out = tmp / "hub"
    r = runner.invoke(cli, ["export", str(ds), "--to", "parquet", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()) == [
        "README.md", "data/train.parquet", "data/val_seen.parquet"]
    for split in ("train", "val_seen"):
        entries = orjson.loads((ds / f"R2R_{split}.json").read_bytes())
        assert pq.read_table(out / "data" / f"{split}.parquet").to_pylist() == entries
        assert f"wrote {out / 'data' / f'{split}.parquet'} ({len(entries)} entries)" in r.stderr
    head = card_header((out / "README.md").read_text())
    assert [f["split"] for f in head["configs"][0]["data_files"]] == ["train", "val_seen"]
    assert head["size_categories"] == ["n<1K"]
    again = runner.invoke(cli, ["export", str(ds), "--to", "parquet", "--out", str(out)])
    assert again.exit_code == 1
    assert again.stderr == f"Error: {out} exists - pass --force to replace it\n"
    one = runner.invoke(cli, ["export", str(ds), "--to", "parquet", "--out", str(out),
                              "--split", "val_seen", "--force", "-q"])
    assert (one.exit_code, one.stderr) == (0, "")
    assert sorted(p.name for p in (out / "data").iterdir()) == ["val_seen.parquet"]
    assert sorted(p.name for p in tmp.iterdir() if p.name.startswith(".hub")) == []


def test_a_field_of_two_types_is_refused_by_name():
    with pytest.raises(AnnotationError, match=r"^x.json: entry 2 \(path_id 9\): field 'heading' "
                                              r"is a string, where entry 0 has a number"):
        entries_table([{"path_id": 1, "heading": 0}, {"path_id": 4, "heading": 1.5},
                       {"path_id": 9, "heading": "north"}], Path("x.json"))
    # integers and floats share a float column; a field missing from an entry reads as null
    t = entries_table([{"path_id": 1, "heading": 0}, {"path_id": 4, "heading": 1.5, "x": [1]}],
                      Path("x.json"))
    assert t.to_pylist() == [{"path_id": 1, "heading": 0.0, "x": None},
                             {"path_id": 4, "heading": 1.5, "x": [1]}]


def test_nothing_is_written_when_an_entry_cannot_be_exported(house_two_splits,  # noqa: F811
                                                              monkeypatch):
    tmp, ds, _ = house_two_splits
    import pp_r2r.export.hub as hub

    def refuse(entries, source):
        raise AnnotationError(f"{source}: entry 0: refused")

    monkeypatch.setattr(hub, "entries_table", refuse)
    with pytest.raises(AnnotationError):
        export(ds, "parquet", tmp / "hub")
    assert not (tmp / "hub").exists()
    assert not [p for p in tmp.iterdir() if p.name.startswith(".hub")]
    with pytest.raises(OutputError, match="does not exist"):
        export(ds, "parquet", tmp / "no" / "hub")


def test_without_pyarrow_one_line(house_two_splits, monkeypatch):  # noqa: F811
    tmp, ds, _ = house_two_splits
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    with pytest.raises(MissingDependency, match=r"^export --to parquet needs pyarrow, which "
                                                r"is not installed - pip install -e '\.\[hub\]'"):
        export(ds, "parquet", tmp / "hub")
    r = CliRunner().invoke(cli, ["export", str(ds), "--to", "parquet", "--out", str(tmp / "h")])
    assert r.exit_code == 1 and r.stderr.count("\n") == 1
