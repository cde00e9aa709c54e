"""The one reader of a dataset directory (``pp_r2r.io.dataset``): names checked, files verified
against the manifest, the connectivity folder found by checksum."""

from __future__ import annotations

import orjson
import pytest

from pp_r2r.errors import ChecksumMismatch, InputError
from pp_r2r.io.dataset import CONNECTIVITY_ENV, Dataset, open_source
from pp_r2r.io.jsonio import sha256_bytes
from pp_r2r.io.names import UnsafeName


def _dataset(tmp_path, entries=b"[]", file="R2R_val.json", **record):
    d = tmp_path / "ds"
    d.mkdir()
    (d / "R2R_val.json").write_bytes(entries)
    (d / "deletable_edges").mkdir()
    (d / "deletable_edges" / "R2R_val.json").write_bytes(b"[]")
    split = {"name": "val", "file": file, "num_bytes": len(entries),
             "sha256": sha256_bytes(entries),
             "deletable_edges": {"file": "deletable_edges/R2R_val.json", "num_bytes": 2,
                                 "sha256": sha256_bytes(b"[]")}} | record
    (d / "manifest.json").write_bytes(orjson.dumps({"splits": [split]}))
    return d


def test_reads_what_the_manifest_lists(tmp_path):
    ds = Dataset.open(_dataset(tmp_path, b'[{"a": 1}]'), verify=True)
    assert ds.read_entries("val") == [{"a": 1}]
    assert ds.read_table("R2R_val.json") == []


def test_a_changed_byte_is_refused_when_verifying(tmp_path):
    d = _dataset(tmp_path, b'[{"a": 1}]')
    (d / "R2R_val.json").write_bytes(b'[{"a": 2}]')
    assert Dataset.open(d).read_entries("val") == [{"a": 2}]  # without verify
    with pytest.raises(ChecksumMismatch) as err:
        Dataset.open(d, verify=True).read_entries("val")
    want, got = sha256_bytes(b'[{"a": 1}]'), sha256_bytes(b'[{"a": 2}]')
    assert str(err.value) == (
        f"{d / 'R2R_val.json'}: not the file the manifest lists (rule 'checksum': 10 bytes, "
        f"SHA-256 {got}; the manifest's splits record says 10 bytes, "
        f"SHA-256 {want}) - the file changed after the build: check the dataset with "
        f"pp-r2r validate {d}, or pass --no-verify to use it anyway")


@pytest.mark.parametrize("file", ["../R2R_val.json", "/etc/passwd", "a/b.json", "a\x00b"])
def test_a_split_name_that_escapes_is_refused(tmp_path, file):
    d = _dataset(tmp_path, file=file)
    with pytest.raises(UnsafeName, match=r"manifest.json: splits\[0\]: field 'file': "):
        Dataset.open(d).splits


def test_a_table_name_that_escapes_is_refused(tmp_path):
    d = _dataset(tmp_path, deletable_edges={"file": "../../x.json"})
    with pytest.raises(UnsafeName, match=r"field 'deletable_edges.file': '../../x.json' has"):
        Dataset.open(d).splits


def test_a_split_that_is_a_folder_is_refused(tmp_path):
    d = _dataset(tmp_path)
    (d / "R2R_val.json").unlink()
    (d / "R2R_val.json").mkdir()
    with pytest.raises(InputError, match="not a regular file"):
        Dataset.open(d).read_entries("val")


def test_a_lone_split_file_comes_with_its_dataset(tmp_path):
    d = _dataset(tmp_path)
    ds, [split] = open_source(d / "R2R_val.json")
    assert ds is not None and split.name == "val" and split.table == d / "deletable_edges" / \
        "R2R_val.json"


def test_connectivity_found_by_checksum(tmp_path, monkeypatch):
    conn = tmp_path / "conn"
    conn.mkdir()
    (conn / "s_connectivity.json").write_bytes(b"[]")
    d = _dataset(tmp_path)
    m = orjson.loads((d / "manifest.json").read_bytes())
    m["inputs"] = {"connectivity": [{"scan": "s", "file": "s_connectivity.json",
                                     "sha256": sha256_bytes(b"[]")}]}
    (d / "manifest.json").write_bytes(orjson.dumps(m))
    monkeypatch.delenv(CONNECTIVITY_ENV, raising=False)
    assert Dataset.open(d).connectivity() is None
    monkeypatch.setenv(CONNECTIVITY_ENV, str(conn))
    assert Dataset.open(d).connectivity() == conn
    (conn / "s_connectivity.json").write_bytes(b"[ ]")  # another file: not the one
    assert Dataset.open(d).connectivity() is None
    (conn / "s_connectivity.json").write_bytes(b"[]")
    monkeypatch.delenv(CONNECTIVITY_ENV)
    m["inputs"]["connectivity_folder"] = str(conn)
    (d / "manifest.json").write_bytes(orjson.dumps(m))
    assert Dataset.open(d).connectivity() == conn


def test_the_one_manifest_reader(tmp_path):
    """manifest_bytes locates and reads manifest.json for Dataset.open and validate alike:
    the bytes as stored, a missing one and one linked out of the folder named as such."""
    from pp_r2r.io.manifest import ManifestNotFound, manifest_bytes
    from pp_r2r.io.names import UnsafeName

    d = tmp_path / "ds"
    d.mkdir()
    with pytest.raises(ManifestNotFound, match="no manifest.json"):
        manifest_bytes(d)
    (tmp_path / "elsewhere.json").write_bytes(b'{"splits": []}')
    (d / "manifest.json").symlink_to(tmp_path / "elsewhere.json")
    with pytest.raises(UnsafeName, match="leads out of"):
        manifest_bytes(d)
    (d / "manifest.json").unlink()
    (d / "manifest.json").write_bytes(b'{"splits": [] }')
    assert manifest_bytes(d) == (d / "manifest.json", b'{"splits": [] }')
