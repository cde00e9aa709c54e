"""What the hostile-input tests share (tests/test_hostile_*.py, tests/test_download_hostile.py).

* :func:`confined`: a block that may read only its working folders and the installation, and
  change nothing but its output folder. Every file opened on the thread that runs the block is
  recorded by an audit hook (``open`` is raised by ``open()``, ``io.open`` and ``os.open``
  alike), symbolic links resolved, and the tree around the folders is compared before and
  after.
* :func:`no_hang`: a block that fails, instead of waiting for ever, when it blocks (on a named
  pipe without a writer, say).
* :func:`house_dataset`: a small dataset built from the hand-drawn ``house`` scan of
  ``conftest.py``, with a bait folder beside it that holds valid-looking copies of its files,
  where a hostile name would lead.
* :func:`rerecord`: the manifest made to vouch for a file changed after the build (its size and
  SHA-256 recorded anew), for the checks behind the checksum.
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
import threading
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import orjson

import pp_r2r
from conftest import HOUSE, HOUSE_EDGES, house_entry, sources, write_json, write_scan
from pp_r2r.io.jsonio import sha256_bytes
from pp_r2r.io.schemas import schema_dir

_watch: dict = {"thread": None, "opened": None, "removed": None}


def _audit(event, args):
    if event in ("open", "shutil.rmtree") and threading.get_ident() == _watch["thread"]:
        path = args[0]
        if isinstance(path, (str, bytes, os.PathLike)):
            _watch["opened" if event == "open" else "removed"].append(Path(os.fsdecode(path)))


sys.addaudithook(_audit)  # cheap while no test watches (one comparison per event)


def _snapshot(root: Path, skip: Path) -> dict:
    out = {}
    for p in root.rglob("*"):
        if p == skip or skip in p.parents:
            continue
        st = p.lstat()
        out[str(p.relative_to(root))] = (st.st_mode, st.st_size, st.st_mtime_ns)
    return out


def _inside(path: Path, folders) -> bool:
    real = path.resolve()
    return any(real == a.resolve() or a.resolve() in real.parents for a in folders)


@contextmanager
def confined(tmp_path: Path, to: Path, *folders: Path):
    """Asserts that the block opens no file outside ``to``, ``folders`` and the installation
    (the package, its schemas, Python; matplotlib's font cache once it is imported), and
    changes nothing under ``tmp_path`` outside ``to``.
    """
    before = _snapshot(tmp_path, to)
    _watch.update(thread=threading.get_ident(), opened=[], removed=[])
    try:
        yield
    finally:
        opened, removed, _watch["thread"] = _watch["opened"], _watch["removed"], None
    allowed = [to, *folders, Path(pp_r2r.__file__).parent, schema_dir(), Path(sys.prefix),
               Path(sys.base_prefix)]
    if "matplotlib" in sys.modules:
        mpl = sys.modules["matplotlib"]
        allowed += [Path(mpl.get_cachedir()), Path(mpl.get_configdir())]
    assert [p for p in removed if not _inside(p, [to])] == []
    if removed:  # shutil.rmtree opens the entries of the folders it removes by their names
        opened = [p for p in opened if p.is_absolute() or len(p.parts) != 1]
    outside = [p for p in opened if not _inside(p, allowed)]
    assert not outside, f"opened outside the working folders: {outside}"
    after = _snapshot(tmp_path, to)
    assert after == before, f"changed outside {to}: {sorted(set(after) ^ set(before))}"


@contextmanager
def no_hang(seconds: int = 20):
    """Fails the block with ``TimeoutError`` when it runs longer than ``seconds`` (it would
    otherwise wait for ever on a pipe)."""

    def expire(signum, frame):
        raise TimeoutError(f"still running after {seconds} s: it blocked")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@dataclass(frozen=True)
class House:
    """A built dataset and the folders around it (all under ``root``)."""

    root: Path
    conn: Path
    """The connectivity folder (``house_connectivity.json``)."""
    ds: Path
    """The dataset directory, ``root/work/out/pp_r2r/1.0.0``."""
    bait: Path
    """Outside every working folder: copies of the dataset's files and of the connectivity
    file, and ``secret.json``."""
    out: Path
    """Where a command may write (empty, not made)."""

    @property
    def manifest(self) -> Path:
        return self.ds / "manifest.json"

    @property
    def split(self) -> Path:
        """The first split file (``splits[0]``, train), the one every command reads first."""
        return self.ds / "R2R_train.json"

    def read_manifest(self) -> dict:
        return orjson.loads(self.manifest.read_bytes())

    def write_manifest(self, m: dict) -> None:
        self.manifest.write_bytes(orjson.dumps(m))

    @property
    def folders(self) -> tuple[Path, ...]:
        """What the commands may read: the dataset and the connectivity folder."""
        return self.ds, self.conn


def house_dataset(root: Path, **build) -> House:
    """Build a small dataset of the ``house`` scan under ``root/work`` (paths 1 and 2 of train
    are perturbable; val_seen has one path), and the bait folder ``root/bait``."""
    from pp_r2r.builder import build_dataset

    work = root / "work"
    conn = work / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    train = write_json(work / "R2R_train.json", [
        house_entry(1, ["a", "b", "c", "d"]), house_entry(2, ["e", "f", "g"]),
        house_entry(3, ["d", "t"])])
    val = write_json(work / "R2R_val_seen.json", [house_entry(7, ["f", "b", "c"])])
    result = build_dataset(conn, sources([train, val]), work / "out", **{"radius": "none", **build})
    bait = root / "bait"
    shutil.copytree(result.directory, bait)
    shutil.copy(conn / "house_connectivity.json", bait)
    (bait / "secret.json").write_text('{"secret": true}')
    return House(root, conn, result.directory, bait, root / "result")


def rerecord(house: House, rel: str) -> None:
    """Record the size and SHA-256 of ``rel`` (a split file or a table) in the manifest, as if
    the build had written it as it is now."""
    m = house.read_manifest()
    data = (house.ds / rel).read_bytes()
    for s in m["splits"]:
        for record in (s, s["deletable_edges"]):
            if record["file"] == rel:
                record.update(num_bytes=len(data), sha256=sha256_bytes(data))
    house.write_manifest(m)


def change_entry(house: House, change, rel: str = "R2R_train.json") -> None:
    """Apply ``change`` to the first entry of ``rel`` and make the manifest vouch for it."""
    path = house.ds / rel
    entries = orjson.loads(path.read_bytes())
    change(entries[0])
    path.write_bytes(orjson.dumps(entries))
    rerecord(house, rel)


def one_line(stderr: str) -> bool:
    """Whether ``stderr`` is one line (``Error: ...`` and its newline)."""
    return stderr.startswith("Error: ") and stderr.count("\n") == 1 and stderr.endswith("\n")


# --- a dataset made hostile after its build: what every command that reads one refuses ---

ACCEPTED = " - only a plain relative file name inside its folder is accepted"
VALIDATE = "check the dataset with pp-r2r validate {ds}"


def _name(house: House, name: str, field: str = "file") -> str:
    m = house.read_manifest()
    if field == "file":
        m["splits"][0]["file"] = name
    else:
        m["splits"][0]["deletable_edges"]["file"] = name
    house.write_manifest(m)
    return f"{house.manifest}: splits[0]: field '{field}': {name!r}"


def _replace(path: Path, make) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink()
    make(path)


def _changed_byte(house: House) -> str:
    data = house.split.read_bytes()
    changed = data.replace(b'"go"', b'"gO"', 1)
    assert len(changed) == len(data) and changed != data
    house.split.write_bytes(changed)
    record = house.read_manifest()["splits"][0]
    return (f"{house.split}: not the file the manifest lists (rule 'checksum': {len(data)} bytes, "
            f"SHA-256 {sha256_bytes(changed)}; the manifest's splits record says {len(data)} "
            f"bytes, SHA-256 {record['sha256']}) - the file changed after the build: "
            f"{VALIDATE.format(ds=house.ds)}, or pass --no-verify to use it anyway")


def _larger(house: House) -> str:
    """One very large entry in place of the split: refused by its size, before it is read."""
    entries = orjson.loads(house.split.read_bytes())
    entries[0]["instructions"] = ["go " * 3_000_000]
    house.split.write_bytes(orjson.dumps(entries[:1]))
    record = house.read_manifest()["splits"][0]
    return (f"{house.split}: not the file the manifest lists (rule 'checksum': "
            f"{house.split.stat().st_size} bytes; the manifest's splits record says "
            f"{record['num_bytes']} bytes, SHA-256 {record['sha256']}) - the file changed after "
            f"the build: {VALIDATE.format(ds=house.ds)}, or pass --no-verify to use it anyway")


def _not_regular(house: House, make, kind: str) -> str:
    _replace(house.split, make)
    return (f"{house.split}: not a regular file ({kind}) - the manifest lists it as a file; "
            f"{VALIDATE.format(ds=house.ds)}")


def _twice(house: House, field: str) -> str:
    m = house.read_manifest()
    if field == "file":
        m["splits"][1]["file"] = m["splits"][0]["file"]
        at, what = "splits[1]: field 'file'", "splits[0].file"
    else:
        m["splits"][0]["deletable_edges"]["file"] = m["splits"][1]["file"]
        at, what = "splits[1]: field 'file'", "splits[0].deletable_edges.file"
    house.write_manifest(m)
    name = m["splits"][1]["file"]
    return (f"{house.manifest}: {at}: {name!r} is also {what} - each file of a dataset is "
            f"listed once; {VALIDATE.format(ds=house.ds)}")


def _symlink(house: House, rel: str, field: str, shown: str) -> str:
    target = house.bait / rel
    _replace(house.ds / rel, lambda p: p.symlink_to(target, target_is_directory=target.is_dir()))
    return (f"{house.manifest}: splits[0]: field '{field}': {shown!r} leads out of {house.ds} "
            f"(through a symbolic link to {house.bait.resolve() / shown}) - only files inside the "
            "folder "
            "are read")


def _manifest_link(house: House) -> str:
    _replace(house.manifest, lambda p: p.symlink_to(house.bait / "manifest.json"))
    return (f"{house.ds}: manifest.json: 'manifest.json' leads out of {house.ds} (through a "
            f"symbolic link to {house.bait.resolve() / 'manifest.json'}) - only files inside the "
            "folder are read")


def _manifest_fifo(house: House) -> str:
    _replace(house.manifest, os.mkfifo)
    return f"{house.manifest}: not a regular file (a named pipe)"


DATASET_CASES = {
    "dotdot": lambda h: _name(h, os.path.relpath(h.bait / "R2R_train.json", h.ds))
    + " has a '..' part" + ACCEPTED,
    "absolute": lambda h: _name(h, "/etc/passwd") + " is an absolute path" + ACCEPTED,
    "nul": lambda h: _name(h, "R2R_train.json\x00../x") + " holds a control character"
    + ACCEPTED,
    "newline": lambda h: _name(h, "R2R_train.json\n") + " holds a control character" + ACCEPTED,
    "separator": lambda h: _name(h, "deletable_edges/R2R_train.json")
    + " holds a '/' (a plain file name is expected)" + ACCEPTED,
    "table-dotdot": lambda h: _name(h, "deletable_edges/../../../../../bait/secret.json",
                                    "deletable_edges.file") + " has a '..' part" + ACCEPTED,
    "symlink-out": lambda h: _symlink(h, "R2R_train.json", "file", "R2R_train.json"),
    "symlinked-folder-out": lambda h: _symlink(h, "deletable_edges", "deletable_edges.file",
                                               "deletable_edges/R2R_train.json"),
    "manifest-symlink-out": _manifest_link,
    "listed-twice": lambda h: _twice(h, "file"),
    "table-is-a-split": lambda h: _twice(h, "table"),
    "a-folder": lambda h: _not_regular(h, Path.mkdir, "a folder"),
    "a-fifo": lambda h: _not_regular(h, os.mkfifo, "a named pipe"),
    "manifest-fifo": _manifest_fifo,
    "changed-byte": _changed_byte,
    "very-large-entry": _larger,
}
"""Case name -> a function that makes the dataset of a :class:`House` hostile and returns the
one line every command that reads it must refuse it with (without ``Error: ``)."""
