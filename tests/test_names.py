"""The one rule for names taken from inputs (``pp_r2r.io.names``), on hand-picked and generated
names: nothing that could reach outside its folder gets through."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pp_r2r.io.names import UnsafeName, check_id, check_name, inside, name_problem


@pytest.mark.parametrize("name", ["R2R_train.json", "a.b.c", "x-y_z.jsonl.gz", "..json"])
def test_plain_names_pass(name):
    assert name_problem(name) is None


@pytest.mark.parametrize("name, why", [
    ("", "is empty"),
    ("..", "has a '..' part"),
    ("a/../b", "has a '..' part"),
    ("a/b", "holds a '/' (a plain file name is expected)"),
    ("/etc/passwd", "is an absolute path"),
    ("a\\b", "holds a backslash"),
    ("a\x00b", "holds a control character"),
    ("a\nb", "holds a control character"),
    ("./a", "has an empty or '.' part"),
    (3, "is a int, not a file name"),
])
def test_names_that_are_refused(name, why):
    assert name_problem(name) == why


def test_subfolders_only_where_allowed():
    assert name_problem("deletable_edges/R2R_train.json", subfolders=True) is None
    assert name_problem("deletable_edges/../../x", subfolders=True) == "has a '..' part"
    assert name_problem("a//b", subfolders=True) == "has an empty or '.' part"
    assert name_problem("a/./b", subfolders=True) == "has an empty or '.' part"


def test_error_names_where_and_what_is_accepted():
    with pytest.raises(UnsafeName) as err:
        check_name("../R2R_val.json", "out/x/1.0.0/manifest.json: splits[0]: field 'file'")
    assert str(err.value) == (
        "out/x/1.0.0/manifest.json: splits[0]: field 'file': '../R2R_val.json' has a '..' part"
        " - only a plain relative file name inside its folder is accepted")


def test_a_symlink_that_leads_out_is_refused(tmp_path):
    folder, outside = tmp_path / "ds", tmp_path / "secret.json"
    folder.mkdir()
    outside.write_text("[]")
    (folder / "R2R_val.json").symlink_to(outside)
    (folder / "ok.json").write_text("[]")
    assert inside(folder, "ok.json", "w") == folder / "ok.json"
    with pytest.raises(UnsafeName, match="leads out of"):
        inside(folder, "R2R_val.json", "manifest.json: splits[0]: field 'file'")


def test_a_symlinked_subfolder_that_leads_out_is_refused(tmp_path):
    folder = tmp_path / "ds"
    folder.mkdir()
    (tmp_path / "elsewhere").mkdir()
    (folder / "deletable_edges").symlink_to(tmp_path / "elsewhere")
    with pytest.raises(UnsafeName, match="leads out of"):
        inside(folder, "deletable_edges/x.json", "w", subfolders=True)


@pytest.mark.parametrize("scan", ["17DRP5sb8fy", "house", "demoLoft001", "a_b-c"])
def test_scan_ids(scan):
    assert check_id(scan, "w") == scan


@pytest.mark.parametrize("scan", ["", "../x", "a/b", "a\x00", "a\n", "a" * 65, "a b", 7, None])
def test_not_scan_ids(scan):
    with pytest.raises(UnsafeName, match="is not a scan id - letters, digits"):
        check_id(scan, "R2R_x.json: entry 0: field 'scan'")


_PIECES = st.sampled_from(["..", ".", "", "/", "\\", "\x00", "\n", "a", "b.json", "/etc",
                           "C:\\", "~", "%2e%2e", "deletable_edges"])


_FOLDER = Path(tempfile.mkdtemp(prefix="pp-r2r-names-"))


@pytest.mark.slow  # many generated names: make test-fast leaves it out
@settings(max_examples=300, deadline=None)
@given(st.lists(_PIECES, min_size=1, max_size=6).map("".join), st.booleans())
def test_no_accepted_name_leaves_its_folder(name, subfolders):
    folder = _FOLDER
    try:
        path = inside(folder, name, "w", subfolders=subfolders)
    except UnsafeName:
        return
    real = os.path.realpath(path)
    assert real.startswith(os.path.realpath(folder) + os.sep)
    assert "\x00" not in name and not os.path.isabs(name)


@pytest.mark.slow  # many generated names: make test-fast leaves it out
@settings(max_examples=500, deadline=None)
@given(st.lists(st.one_of(st.text(alphabet="ab_- \n\x00é", max_size=5),
                          st.sampled_from(["a" * 64, "a" * 65, "17DRP5sb8fy", 3, None])),
                max_size=5))
def test_a_path_of_ids_as_each_id_alone(values):
    """are_ids_shaped (one match over the joined path) answers as is_id_shaped per viewpoint."""
    from pp_r2r.io.names import are_ids_shaped, is_id_shaped

    assert are_ids_shaped(values) == (bool(values) and all(map(is_id_shaped, values)))


def test_one_is_id_for_every_reader():
    """The entry-id test of validate, render's look-up and eval's NDH predictions is
    io.names.is_id: an int (not a bool) or a non-empty str, subclasses included."""
    import enum

    from pp_r2r.evaluate import _inst_idx
    from pp_r2r.io.names import id_text, is_id

    class Code(enum.IntEnum):
        A = 7

    assert [is_id(v) for v in (0, -1, "x", Code.A, "", False, 1.0, None, [1])] == [
        True, True, True, True, False, False, False, False, False]
    assert [id_text(v) for v in (5593, "5593", True)] == ["5593", "5593", None]
    assert _inst_idx({"inst_idx": 108}) == "108" and _inst_idx({"inst_idx": True}) is None
