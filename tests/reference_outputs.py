"""The outputs of pp-r2r at commit 0959174 on the real data, to show that later code keeps them.

The layered redesign (package tree, validate as rule registry, jsonschema-rs) was to leave every
output as it was: the dataset directories of ``build`` (radius ``none`` and ``mean``, one and two
deletions, every ground-truth policy), ``stats`` in every format, the ``validate`` reports,
``eval``'s JSON and per-episode records and ``render``'s SVG. :data:`CASES` runs each command
in a scratch folder where ``data`` links to ``../shared/data``, so that every path the outputs
mention is the same on every machine; every file a case writes is hashed (SHA-256) after
:func:`normalise`.

``python tests/reference_outputs.py record`` runs the cases with the code of commit 0959174
(checked out with ``git worktree`` into a temporary folder) and writes
``tests/data/reference_outputs.json``; ``tests/test_reference_outputs.py`` runs them with the
code of the working tree and compares.

Changes made on purpose since, each by an issue, are not differences: a case may give newer
code other options (``argv_new``: today's behaviour of a command whose default changed), and
:func:`normalise` drops, on both sides, only what an issue added or replaced (listed there).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REAL_DATA = ROOT.parent / "shared" / "data"
RECORD = ROOT / "tests" / "data" / "reference_outputs.json"
COMMIT = "0959174"

VAL = ["data/R2R/R2R_val_seen.json", "data/R2R/R2R_val_unseen.json"]
ALL = ["data/R2R/R2R_train.json", *VAL, "data/R2R/R2R_test.json"]
CONN = ["--connectivity", "data/connectivity"]


@dataclass(frozen=True)
class Case:
    """One command; ``outputs`` are the files (or folders) it writes, relative to the scratch
    folder, ``stdout`` whether its standard output is an output too."""

    name: str
    argv: tuple[str, ...]
    outputs: tuple[str, ...] = ()
    stdout: bool = False
    argv_new: tuple[str, ...] | None = None
    exit_code: int = 0
    without_graphs: bool = False
    """Run with the scratch folder's ``data`` link away, so that the connectivity folder the
    build recorded (issue 17 point 3: ``inputs.connectivity_folder``, looked in when no
    ``--connectivity`` is given) is not there, as in 0959174, which did not look."""


def _build(name: str, inputs: list[str], *options: str) -> Case:
    return Case(f"build-{name}", ("build", *CONN, *inputs, "--out", "out", "--name", name,
                                  "--quiet", *options), (f"out/{name}",))


def _ds(name: str) -> str:
    return f"out/{name}/1.0.0"


BUILDS = [
    _build("none", ALL, "--radius", "none"),
    _build("mean", ALL),
    _build("local", VAL, "--gt-policy", "local-detour"),
    _build("replan", VAL, "--gt-policy", "replan", "--radius", "none"),
    _build("k2", VAL, "--deletions", "2"),
    _build("k2-replan", VAL, "--deletions", "2", "--gt-policy", "replan", "--radius", "none"),
    _build("k2-consecutive", VAL, "--deletions", "2", "--consecutive", "--gt-policy",
           "local-detour"),
    _build("k3", ["data/R2R/R2R_val_seen.json"], "--deletions", "3", "--radius", "none"),
]

STATS = [
    *(Case(f"stats-none-{fmt}", ("stats", _ds("none"), *CONN, "--compare", "paper", "--format",
                                 fmt, "--quiet"), stdout=True)
      for fmt in ("markdown", "csv", "latex", "json")),
    *(Case(f"stats-{name}-{fmt}", ("stats", _ds(name), *CONN, "--format", fmt, "--quiet"),
           stdout=True)
      for name in ("mean", "local", "k2", "k2-replan", "k3") for fmt in ("markdown", "json")),
    Case("stats-k2-compare", ("stats", _ds("k2"), "--compare", "paper", "--quiet"),
         stdout=True, without_graphs=True),
    Case("stats-r2r-files", ("stats", *CONN, *VAL, "--radius", "none", "--format", "json",
                             "--quiet"), stdout=True),
    Case("stats-r2r-files-k2", ("stats", *CONN, VAL[0], "--deletions", "2", "--gt-policy",
                                "replan", "--format", "markdown", "--quiet"), stdout=True),
]

VALIDATE = [
    *(Case(f"validate-{name}-{fmt}", ("validate", _ds(name), *CONN, "--annotations",
                                      "data/R2R", "--format", fmt), stdout=True)
      for name in ("none", "mean") for fmt in ("text", "json")),
    *(Case(f"validate-{name}", ("validate", _ds(name), *CONN, "--annotations", "data/R2R"),
           stdout=True)
      for name in ("local", "replan", "k2", "k2-replan", "k2-consecutive", "k3")),
    Case("validate-k2-nographs", ("validate", _ds("k2"), "--format", "json"), stdout=True,
         without_graphs=True),
]


def _eval(name: str, ds: str, split: str, *options: str, argv_new=None) -> Case:
    per = f"eval/{name}.jsonl"
    argv = ("eval", "--dataset", _ds(ds), "--split", split, *CONN, "--format", "json",
            "--per-episode", per, "--quiet", *options)
    return Case(f"eval-{name}", argv, (per,), stdout=True,
                argv_new=None if argv_new is None else (*argv, *argv_new))


EVAL = [
    _eval("none-unseen-oracle", "none", "val_unseen", "--oracle"),
    _eval("none-unseen-stop", "none", "val_unseen", "--stop"),
    _eval("none-seen-oracle-full", "none", "val_seen", "--oracle", "--graph", "full"),
    _eval("mean-seen-oracle", "mean", "val_seen", "--oracle"),
    _eval("k2-seen-oracle", "k2", "val_seen", "--oracle"),
    _eval("k2-unseen-stop", "k2", "val_unseen", "--stop"),
    _eval("k2-replan-seen-oracle-full", "k2-replan", "val_seen", "--oracle", "--graph", "full"),
    # trajectories along the original R2R paths, through the deleted edge: scored by today's
    # rule ("count") since the refusal of deleted-edge moves became the default
    _eval("none-unseen-original", "none", "val_unseen", "--results", "preds/original.json",
          argv_new=("--invalid-moves", "count")),
    _eval("k2-seen-original", "k2", "val_seen", "--results", "preds/original-k2.json",
          argv_new=("--invalid-moves", "count")),
    _eval("none-seen-original-full", "none", "val_seen", "--results",
          "preds/original-seen.json", "--graph", "full", argv_new=("--invalid-moves", "count")),
    Case("eval-r2r-file-oracle", ("eval", "--dataset", "data/R2R/R2R_val_seen.json", *CONN,
                                  "--oracle", "--format", "json", "--quiet"), stdout=True),
    Case("eval-none-seen-table", ("eval", "--dataset", _ds("none"), "--split", "val_seen",
                                  *CONN, "--oracle", "--quiet"), stdout=True),
]


def _render(name: str, ds: str, episode: str, *options: str) -> Case:
    # the view fitted to the whole of the path's floors: the default until the path view
    # (fitted to the paths with a margin) became the default
    out = f"figures/{name}.svg"
    argv = ("render", _ds(ds), "--id", episode, "-o", out, *CONN, "--quiet", *options)
    return Case(f"render-{name}", argv, (out,), argv_new=(*argv, "--view", "floor"))


RENDER = [
    _render("episode", "none", "1000005593002"),
    _render("path", "none", "5593"),
    _render("episode-mean", "mean", "1000004332002", "--split", "val_unseen"),
    _render("k2-episode", "k2", "1005593000001"),
    _render("k2-path", "k2", "5593", "--size", "1800x700"),
    _render("local-path", "local", "5593"),
]

CASES = [*BUILDS, *STATS, *VALIDATE, *EVAL, *RENDER]


def _predictions(work: Path) -> None:
    """Trajectories that walk each PP-R2R entry's ``original_path`` (through its deleted edge)."""
    (work / "preds").mkdir(exist_ok=True)
    for name, ds, split in (("original", "none", "R2R_val_unseen.json"),
                            ("original-k2", "k2", "R2R_val_seen.json"),
                            ("original-seen", "none", "R2R_val_seen.json")):
        entries = json.loads((work / _ds(ds) / split).read_bytes())
        preds = [{"instr_id": f"{e['path_id']}_{k}",
                  "trajectory": [[v, 0.0, 0.0] for v in e["original_path"]]}
                 for e in entries for k in range(len(e["instructions"]))]
        (work / "preds" / f"{name}.json").write_text(json.dumps(preds))


def normalise(rel: str, data: bytes) -> bytes:
    """``data`` without what issues changed on purpose since 0959174 (both sides alike).

    * ``manifest.json``: ``generator`` (the builder's versions: a new release records a new
      version), and the fields later issues add: ``inputs.annotations[].release`` and
      ``inputs.connectivity_folder`` (issue 17 points 6 and 3: the known release each input
      is, the folder the graphs were read from).
    * eval: see :func:`_normalise_eval`.
    * ``stats`` outputs: what issue 17 changed, see :func:`normalise_stats`, and in
      ``--format json`` ``source.manifest_sha256``, the SHA-256 of a manifest whose
      ``generator`` changed (issue 15: it recorded a networkx version, though the build never
      imports networkx; it records what the build uses).
    """
    if rel.endswith("manifest.json"):
        m = json.loads(data)
        m.pop("generator", None)
        for a in m.get("inputs", {}).get("annotations", []):
            a.pop("release", None)
        m.get("inputs", {}).pop("connectivity_folder", None)
        return json.dumps(m, sort_keys=True).encode()
    if rel.startswith(("stdout/eval-", "eval/")):
        return _normalise_eval(rel, data)
    if rel.startswith("stdout/stats-"):
        return normalise_stats(data)
    return data


# --- stats: the changes of issue 17, each removed on both sides ------------------------------
# (identity on the outputs of 0959174, which have none of them)

_MD_RULE = re.compile(r"-+(:?)")
_RADIUS_NOTE = re.compile(
    r"The published counts are those of a build with --radius none, which reproduces Tables 1 "
    r"and 2; this dataset was built with --radius \S+, so its perturbable paths, episodes and "
    r"Tables 2 and 3 are not the paper's \(build with --radius none to compare them\)\.")


def _unpad(line: str) -> str:
    """A Markdown table line as stats wrote it before its columns were padded: each cell
    stripped, each rule cell ``---`` or ``---:``."""
    cells = [c.strip() for c in line[2:-2].split(" | ")]
    rules = [_MD_RULE.fullmatch(c) for c in cells]
    if all(rules):
        cells = ["---" + m[1] for m in rules]
    return "| " + " | ".join(cells) + " |"


_ADDED_TABLES = ("Table 3 beside the paper, by the partition found by search",
                 "Agreement with the paper")
"""Titles of the tables ``--compare paper`` added (issue 17, point 11), setting and all."""


def _stats_json(data: bytes) -> bytes:
    import orjson

    stats = orjson.loads(data)
    before = orjson.dumps(stats)
    if isinstance(stats.get("source"), dict):
        stats["source"].pop("manifest_sha256", None)
    stats["notes"] = [n for n in stats["notes"] if not _RADIUS_NOTE.fullmatch(n["text"])]
    stats["definitions"].pop("table3.found_partition", None)
    for split in stats["splits"]:
        split.get("table3", {}).pop("found_partition", None)
    if "comparison" in stats:
        stats["comparison"] = [c for c in stats["comparison"]
                               if not c["metric"].startswith("found_partition.")]
    if orjson.dumps(stats) == before:
        return data
    return orjson.dumps(stats, option=orjson.OPT_INDENT_2 | orjson.OPT_SORT_KEYS) + b"\n"


def _stats_csv(data: bytes) -> bytes:
    """Without the rows whose metric (the third column: the first two hold no comma) is
    ``found_partition*``."""
    lines = data.decode().split("\n")
    return "\n".join(ln for ln in lines
                     if not (ln.split(",") + ["", ""])[2].startswith("found_partition")).encode()


def _stats_latex(data: bytes) -> bytes:
    blocks = data.decode().removesuffix("\n").split("\n\n")
    blocks = [b for b in blocks if not b.startswith(tuple(f"% {t}" for t in _ADDED_TABLES))]
    lines = [ln for ln in "\n\n".join(blocks).split("\n")
             if not (ln.startswith("% ") and _RADIUS_NOTE.fullmatch(ln[2:]))]
    return ("\n".join(lines) + "\n").encode()


def _stats_markdown(data: bytes) -> bytes:
    out: list[str] = []
    dropping = False
    for line in data.decode().split("\n"):
        if line.startswith("### "):
            dropping = line[4:].startswith(_ADDED_TABLES)
        if dropping:
            continue
        if _RADIUS_NOTE.fullmatch(line) and out and out[-1] == "":  # the note's paragraph
            out.pop()
        else:
            out.append(_unpad(line) if line.startswith("| ") and line.endswith(" |") else line)
    return "\n".join(out).encode()


def normalise_stats(data: bytes) -> bytes:
    """``stats`` output without what issue 17 changed on purpose:

    * point 8, Markdown tables padded so that their columns line up: every table line
      (``| ... |``) un-padded (:func:`_unpad`);
    * point 1, the note of ``--compare paper`` on a build with another radius than ``none``
      (:data:`_RADIUS_NOTE`): its Markdown paragraph, its LaTeX comment line, its entry of the
      JSON ``notes``;
    * point 11, Table 3 by the partition found by search and the count of cells that agree:
      the two tables ``--compare paper`` adds (:data:`_ADDED_TABLES`: Markdown sections, LaTeX
      blocks), the JSON's ``table3.found_partition``, ``definitions["table3.found_partition"]``
      and comparison rows ``found_partition.*``, the CSV rows ``found_partition*``.

    A JSON output that changed is written again as stats writes it (sorted keys, indent 2).
    """
    if data.startswith(b"{"):
        return _stats_json(data)
    if data.startswith(b"table,group,metric,"):
        return _stats_csv(data)
    if data.startswith(b"% pp-r2r stats"):
        return _stats_latex(data)
    return _stats_markdown(data)


# --- eval -----------------------------------------------------------------------------------


def _normalise_eval(rel: str, data: bytes) -> bytes:
    """An eval output (JSON summary or Markdown table on stdout, ``--per-episode`` records)
    brought back to the form of 0959174: what later issues added is removed and what they
    reworded is put back, so that an output of 0959174 comes out byte for byte as it went in
    (and its recorded SHA-256 stays valid) and a newer one comes out the same when only those
    changes were made. The Markdown table is the exception (the last point).

    * issue 14 item 3, the refusal of moves along a deleted edge (``--invalid-moves``): the
      summary's ``invalid_moves.policy`` (the rule chosen) and ``invalid_moves.refused``,
      ``deleted_edge_trajectories`` and ``groups[].refused_moves`` (counts); each record's
      ``refused_moves``. With ``--invalid-moves count`` (the cases along the original paths)
      or no move along a deleted edge (the baselines) nothing else changes.
    * issue 17 point 9, the numbering of an invalid move: its record says ``trajectory_step``
      ``k`` (the move from ``trajectory[k]`` to ``trajectory[k + 1]``, numbered as
      ``perturbation.step`` numbers path steps) and ``path_step`` (the deleted step it walks)
      where it said ``step`` ``k + 1`` (the trajectory index it arrived at): put back.
    * issue 17 point 8, eval's Markdown table: transposed (one row per quantity, one column per
      setting and group) and padded; it says ``instructions`` for ``episodes``, labels a
      per-free split's graph ``full`` and gains ``paths`` and ``refused moves`` (and the JSON
      summary ``groups[].num_paths``). Neither layout can be turned into the other, so both
      are read into their numbers (:func:`_table_numbers`): this case's record is the digest
      of 0959174's numbers.
    """
    if rel.endswith("table"):
        return _table_numbers(data)
    if rel.startswith("eval/"):  # JSON Lines, one record a line, as evaluate writes them
        import orjson

        records = [orjson.loads(line) for line in data.splitlines()]
        for r in records:
            r.pop("refused_moves", None)
            r["invalid_moves"] = [_old_move(m) for m in r["invalid_moves"]]
        return b"".join(orjson.dumps(r) + b"\n" for r in records)
    s = json.loads(data)
    if isinstance(s.get("invalid_moves"), dict):
        s["invalid_moves"].pop("policy", None)
        s["invalid_moves"].pop("refused", None)
    s.pop("deleted_edge_trajectories", None)
    for g in s.get("groups", []):
        g.pop("refused_moves", None)
        g.pop("num_paths", None)
    return json.dumps(s, sort_keys=True).encode()


_TABLE_NUMBERS = ("instructions", "TL", "NE", "SR", "OSR", "SPL", "SPL_gt", "nDTW", "SDTW", "CLS",
                  "invalid moves")


def _table_numbers(data: bytes) -> bytes:
    """The numbers of an eval Markdown table, in either layout: for each row of 0959174's (one
    per setting and group) or column of today's, the split, the setting and
    :data:`_TABLE_NUMBERS`, as they are printed."""
    cells = [[c.strip() for c in line.strip()[1:-1].split("|")]
             for line in data.decode().splitlines() if line.startswith("|")]
    head, body = cells[0], cells[2:]
    if head[0] == "split":  # 0959174: | split | setting | graph | episodes | TL | ... |
        names = ["split", "setting", "graph", *_TABLE_NUMBERS]
        out = [{k: v for k, v in zip(names, row) if k != "graph"} for row in body]
    else:  # | split | setting | group ... |, a row per quantity, "TL (m)" for TL
        rows = {row[0].split(" (")[0]: row[1:] for row in body}
        out = [{"split": head[0], "setting": head[1] if i == 0 else f"{head[1]}, {column}",
                **{k: rows[k][i] for k in _TABLE_NUMBERS}}
               for i, column in enumerate(head[1:])]
    return json.dumps(out, sort_keys=True).encode()


def _old_move(move: dict) -> dict:
    """An invalid move's record as 0959174 wrote it (see :func:`_normalise_eval`)."""
    if "trajectory_step" not in move:
        return move
    rest = {k: v for k, v in move.items() if k not in ("trajectory_step", "path_step")}
    return {"step": move["trajectory_step"] + 1, **rest}


def _env(code: Path | None) -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "CI", "PP_R2R_CONNECTIVITY")}
    env["SOURCE_DATE_EPOCH"] = ""
    env.pop("SOURCE_DATE_EPOCH")
    if code is not None:
        env["PYTHONPATH"] = str(code)
    env["PYTHONHASHSEED"] = "0"
    return env


def run_cases(work: Path, code: Path | None = None, cases=CASES, new: bool = True) -> dict:
    """Run ``cases`` in ``work`` with the package at ``code`` (default: the installed one);
    ``{output name: sha256}``. ``new`` uses each case's :attr:`Case.argv_new`."""
    work.mkdir(parents=True, exist_ok=True)
    link = work / "data"
    if not link.exists():
        link.symlink_to(REAL_DATA.resolve())
    (work / "eval").mkdir(exist_ok=True)
    (work / "figures").mkdir(exist_ok=True)
    env = _env(code)
    digests: dict[str, str] = {}
    for case in cases:
        if case.name.startswith("eval-") and not (work / "preds").is_dir():
            _predictions(work)
        argv = case.argv_new if (new and case.argv_new is not None) else case.argv
        if case.without_graphs:
            link.rename(work / "data.away")
        try:
            done = subprocess.run([sys.executable, "-m", "pp_r2r", *argv], cwd=work, env=env,
                                  capture_output=True)
        finally:
            if case.without_graphs:
                (work / "data.away").rename(link)
        if done.returncode != case.exit_code:
            raise RuntimeError(f"{case.name}: exit {done.returncode}\n{done.stderr.decode()}")
        if case.stdout:
            rel = f"stdout/{case.name}"
            digests[rel] = hashlib.sha256(normalise(rel, done.stdout)).hexdigest()
        for out in case.outputs:
            path = work / out
            files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
            for f in files:
                rel = f.relative_to(work).as_posix()
                digests[rel] = hashlib.sha256(normalise(rel, f.read_bytes())).hexdigest()
    return digests


def record() -> None:
    """Run the cases with the code of :data:`COMMIT` and write :data:`RECORD`."""
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree),
                        COMMIT], check=True, capture_output=True)
        try:
            digests = run_cases(Path(tmp) / "work", tree, new=False)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
                           check=True)
    RECORD.parent.mkdir(parents=True, exist_ok=True)
    RECORD.write_text(json.dumps({"commit": COMMIT, "sha256": digests}, indent=1,
                                 sort_keys=True) + "\n")
    print(f"{len(digests)} outputs recorded in {RECORD}")


def check(new: bool = True) -> int:
    """Run the cases with the working tree's code; print each output that differs."""
    recorded = json.loads(RECORD.read_text())["sha256"]
    with tempfile.TemporaryDirectory() as tmp:
        digests = run_cases(Path(tmp), ROOT, new=new)
    changed = sorted(k for k in recorded.keys() | digests.keys()
                     if digests.get(k) != recorded.get(k))
    for k in changed:
        print(f"differs: {k}")
    print(f"{len(recorded) - len(changed)} of {len(recorded)} outputs as recorded")
    return 1 if changed else 0


if __name__ == "__main__":
    if sys.argv[1:] == ["record"]:
        record()
    elif sys.argv[1:2] == ["check"] and set(sys.argv[2:]) <= {"--old-argv"}:
        sys.exit(check(new="--old-argv" not in sys.argv[2:]))
    else:
        sys.exit(f"usage: {sys.argv[0]} record | check [--old-argv]")
