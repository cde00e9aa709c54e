"""The golden outputs: SHA-256 of every split file and deletable-edge table of the builds in
:data:`CASES`, made from the real data (``../shared/data``) and kept in
``tests/data/golden.json``.

A build's split files and tables are its contract: the same inputs and options give the same
bytes. ``tests/test_golden.py`` runs each case with the code of the working tree and compares
every digest with the recorded one, byte for byte (the manifests are left out: they name the
builder's version and the input folders, which differ from one release or machine to the next).

When a change alters these outputs on purpose, record them again and commit the new file with
the change::

    python tests/golden.py --record          # or: make golden

``python tests/golden.py`` alone compares and lists each output that differs.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REAL_DATA = ROOT.parent / "shared" / "data"
RECORD = ROOT / "tests" / "data" / "golden.json"

_R2R = ("R2R/R2R_test.json", "R2R/R2R_train.json", "R2R/R2R_val_seen.json",
        "R2R/R2R_val_unseen.json")
_VAL = ("R2R/R2R_val_seen.json", "R2R/R2R_val_unseen.json")
_NDH = ("NDH/val_seen.json", "NDH/val_unseen.json")

CASES: dict[str, tuple[str, ...]] = {
    "none": (*_R2R, "--radius", "none"),
    "mean": (*_R2R, "--radius", "mean"),
    "local": (*_VAL, "--gt-policy", "local-detour"),
    "replan": (*_VAL, "--gt-policy", "replan"),
    "k2": (_VAL[0], "--deletions", "2", "--gt-policy", "replan"),
    "k2c": (_VAL[0], "--deletions", "2", "--consecutive"),
    "k3": (_VAL[1], "--deletions", "3", "--radius", "none"),
    "ndh": _NDH,
    "ndhn": (*_NDH, "--radius", "none"),
    "ndhp": (*_NDH, "--path-field", "player_path"),
    "ndht": (*_NDH, "--path-field", "trusted_path"),
}
"""Each case's ``pp-r2r build`` arguments after ``--connectivity``: input files (relative to
the data folder; ``.json``) and options. The dataset is named after the case."""


def build_argv(name: str, data: Path, out: Path) -> list[str]:
    """``pp-r2r build`` arguments of case ``name``, reading ``data`` and writing into ``out``."""
    args = [str(data / a) if a.endswith(".json") else a for a in CASES[name]]
    return ["build", "--connectivity", str(data / "connectivity"), *args, "--name", name,
            "--out", str(out), "--quiet"]


def build(name: str, data: Path, out: Path) -> Path:
    """Run case ``name`` through the command line (in this process) and return the dataset
    directory it wrote."""
    from pp_r2r.cli import cli

    cli.main(build_argv(name, data, out), prog_name="pp-r2r", standalone_mode=False)
    return out / name / "1.0.0"


def digests(name: str, directory: Path) -> dict[str, str]:
    """``{"NAME/relative path": sha256}`` of every file of a dataset directory but its
    manifest."""
    return {f"{name}/{f.relative_to(directory).as_posix()}":
            hashlib.sha256(f.read_bytes()).hexdigest()
            for f in sorted(directory.rglob("*"))
            if f.is_file() and f.name != "manifest.json"}


def recorded() -> dict[str, str]:
    """The digests in :data:`RECORD`."""
    return json.loads(RECORD.read_text())["sha256"]


def differences(found: dict[str, str], expected: dict[str, str]) -> list[str]:
    """The outputs whose digest differs, or that only one side has, sorted."""
    return sorted(k for k in found.keys() | expected.keys() if found.get(k) != expected.get(k))


def run_all(data: Path, out: Path) -> dict[str, str]:
    """Every case built into ``out``; the digests of all their outputs."""
    found: dict[str, str] = {}
    for name in CASES:
        found.update(digests(name, build(name, data, out)))
    return found


def main(argv: list[str] | None = None) -> int:
    """``--record`` writes :data:`RECORD`; without it, compare and print what differs."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--record", action="store_true", help="write tests/data/golden.json")
    parser.add_argument("--data", type=Path, default=REAL_DATA, help="the real data folder")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        found = run_all(args.data, Path(tmp))
    if args.record:
        RECORD.parent.mkdir(parents=True, exist_ok=True)
        RECORD.write_text(json.dumps({"sha256": found}, indent=1, sort_keys=True) + "\n")
        print(f"{len(found)} outputs recorded in {RECORD}")
        return 0
    changed = differences(found, recorded())
    for k in changed:
        print(f"differs: {k}")
    print(f"{len(found) - len(changed)} of {len(found)} outputs as recorded")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
