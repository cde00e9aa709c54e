"""No name taken from an input reaches the file system (issue 19's property test).

For every place where an input names a file, generated names made of ``..``, ``.``, separators,
NUL and newline, absolute prefixes (the bait folder's own path), ``~`` and a symbolic link
inside the dataset that leads out, are put there, and the reader of that place is run. Each
either refuses the name with a :class:`~pp_r2r.errors.PPR2RError` or reads a file inside its
folder: no file outside the working folders is opened (:func:`hostile.confined`), whatever the
name. The places:

* a manifest's ``splits[].file`` and ``splits[].deletable_edges.file`` (every command that
  reads a dataset, through :class:`pp_r2r.io.dataset.Dataset`);
* a manifest's ``inputs.connectivity[].file``, which the connectivity folder is found by;
* an entry's ``scan``, joined into ``{scan}_connectivity.json`` (build, eval, stats, render,
  the adapters, validate: :class:`pp_r2r.io.connectivity.ConnectivityStore`);
* a manifest's ``inputs.annotations[].file``, looked for in validate's ``--annotations`` and
  in train's ``--r2r``;
* render's figure name, made from ``--id``.

(A split's name in stats' ``--plot`` figure names is checked by the same
:func:`pp_r2r.io.names.check_name`: tests/test_hostile_stats.py.)
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import orjson
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from hostile import House, confined, house_dataset
from pp_r2r.errors import PPR2RError
from pp_r2r.io.annotations import check_entry
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.io.dataset import Dataset
from pp_r2r.render.episodes import default_name
from pp_r2r.train.data import resolve_sources
from pp_r2r.validate import validate_dataset


_ROOT = Path(tempfile.mkdtemp(prefix="pp-r2r-hostile-names-"))
_BAIT = _ROOT / "bait"
_PIECES = st.sampled_from(["..", ".", "/", "\\", "\x00", "\n", "~", "link", "bait",
                           "deletable_edges", "R2R_train.json", "house", "_connectivity.json",
                           "secret.json", str(_BAIT), str(_BAIT) + "/"])
NAMES = st.lists(_PIECES, min_size=1, max_size=6).map("".join)
"""Names of ``..``, ``.``, separators, NUL, newline, ``~``, absolute prefixes (the bait's own
folder) and ``link``, a symbolic link to the bait inside each working folder."""
ESCAPES = ["link/R2R_train.json", "link/secret.json", "../../../../bait/R2R_train.json",
           str(_BAIT / "R2R_train.json"), "R2R_train.json/../link/secret.json", "link"]
"""Names that reach the bait's files from the dataset directory, tried every time."""
SCANS = ["link/house", "../../bait/house", str(_BAIT / "house"), "house/../link/house"]
"""Scan ids whose ``{scan}_connectivity.json`` is the bait's, from the connectivity folder."""


@pytest.fixture(scope="module")
def house() -> House:
    h = house_dataset(_ROOT)
    (h.ds / "link").symlink_to(h.bait, target_is_directory=True)
    (h.conn / "link").symlink_to(h.bait, target_is_directory=True)
    yield h
    shutil.rmtree(_ROOT, ignore_errors=True)


def _with_manifest(house: House, edit, run, folders=()) -> None:
    """``run()`` with the manifest edited by ``edit``, under :func:`confined` (the dataset's
    folders, or ``folders``); the manifest is put back afterwards."""
    original = house.manifest.read_bytes()
    m = orjson.loads(original)
    edit(m)
    house.manifest.write_bytes(orjson.dumps(m))
    try:
        with confined(house.root, house.out, *(folders or house.folders)):
            try:
                run()
            except PPR2RError:
                pass
    finally:
        house.manifest.write_bytes(original)


def _read_everything(house: House) -> None:
    ds = Dataset.open(house.ds, verify=True)
    for split in ds.splits:
        ds.read_entries(split)
        ds.read_table(split)


PROPERTY = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


def test_the_confinement_sees_a_file_read_outside(house):
    """The check the properties rely on fails when a file outside is read."""
    with pytest.raises(AssertionError, match="opened outside the working folders"):
        with confined(house.root, house.out, *house.folders):
            (house.ds / "link" / "secret.json").read_bytes()


def _examples(names):
    def wrap(test):
        for name in reversed(names):
            test = example(name=name)(test)
        return test
    return wrap


@pytest.mark.slow  # seconds: make test-fast leaves it out
@PROPERTY
@given(name=NAMES)
@_examples(ESCAPES)
@pytest.mark.parametrize("field", ["file", "deletable_edges"])
def test_no_split_or_table_name_leaves_the_dataset(house, name, field):

    def edit(m):
        record = m["splits"][0]
        if field == "file":
            record["file"] = name
        else:
            record["deletable_edges"]["file"] = name

    _with_manifest(house, edit, lambda: _read_everything(house))


@pytest.mark.slow  # seconds: make test-fast leaves it out
@PROPERTY
@given(name=NAMES)
@_examples(["link/house_connectivity.json", str(_BAIT / "house_connectivity.json"),
            "../../bait/house_connectivity.json"])
def test_no_recorded_connectivity_name_leaves_its_folder(house, name):

    def edit(m):
        m["inputs"]["connectivity"][0]["file"] = name
        m["inputs"]["connectivity_folder"] = str(house.conn)

    _with_manifest(house, edit, lambda: Dataset.open(house.ds).connectivity())


@PROPERTY
@given(name=NAMES)
@_examples(SCANS)
def test_no_scan_id_leaves_the_connectivity_folder(house, name):
    scan = name
    entry = {"scan": scan, "path": ["a", "b"], "path_id": 1}

    def run():
        check_entry("R2R_x.json", 0, entry)
        ConnectivityStore(house.conn).scan(scan)

    with confined(house.root, house.out, *house.folders):
        try:
            run()
        except PPR2RError:
            pass
        try:
            ConnectivityStore(house.conn).scan(scan)  # on its own, as the adapters call it
        except PPR2RError:
            pass


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=NAMES)
@_examples(["../bait/secret.json", "link/secret.json", str(_BAIT / "secret.json")])
def test_no_input_annotation_name_leaves_the_annotations_folder(house, name):
    annotations = house.root / "work"
    (annotations / "link").is_symlink() or (annotations / "link").symlink_to(house.bait)

    def edit(m):
        m["inputs"]["annotations"][0]["file"] = name

    _with_manifest(house, edit, lambda: validate_dataset(house.ds, annotations=annotations),
                   (house.ds, annotations))


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=NAMES)
@_examples(["../bait/R2R_train.json", str(_BAIT / "R2R_train.json"), "link/R2R_train.json"])
def test_no_r2r_file_name_leaves_the_r2r_folder(house, name):
    """train's --r2r: the R2R files are looked for there by the names the manifest records,
    which must be plain names (``link/...``, through a link in the folder, is refused too)."""
    r2r = house.root / "work"
    (r2r / "link").is_symlink() or (r2r / "link").symlink_to(house.bait)

    def edit(m):
        m["inputs"]["annotations"][0]["file"] = name

    _with_manifest(house, edit, lambda: resolve_sources(house.ds, r2r, house.conn, verify=False),
                   (house.ds, r2r))


@settings(max_examples=300, deadline=None)
@given(episode_id=st.text(min_size=1, max_size=300))
def test_a_figure_named_by_an_id_is_a_plain_name_in_the_working_folder(episode_id):
    name = default_name(episode_id)
    assert "/" not in name and "\x00" not in name and name not in (".", "..")
    assert Path(name).parent == Path(".") and name.endswith(".png")
