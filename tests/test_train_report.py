"""``pp-r2r train-report`` over seeds, on hand-made run directories with known numbers: the
grouping, mean and standard deviation, the paired comparison with its t interval, and the
figure of SPL against the share of perturbed data."""

from __future__ import annotations

import math
import os

import orjson
import pytest
from click.testing import CliRunner

from hostile import no_hang
from pp_r2r.cli import cli
from pp_r2r.train.aggregate import CELLS, t_quantile
from pp_r2r.train.config import TrainConfig

SHA_A, SHA_B = "a" * 64, "b" * 64
T2 = 4.302652729911275  # t(0.975, 2), from tables


def make_run(root, name, variant, seed, numbers, sha=SHA_A, iters=100, log=(), **cfg):
    """A finished run directory: every cell 10.0 but those in ``numbers``
    (``{(split, setting, metric): value}``)."""
    config = TrainConfig(variant=variant, seed=seed, iters=iters, init="pre.pt", **cfg)
    ev = {}
    for split, setting, metric in CELLS:
        value = numbers.get((split, setting, metric), 10.0)
        ev.setdefault(split, {}).setdefault(setting, {"metrics": {}})["metrics"][metric] = value
    results = {"variant": variant, "seed": seed, "iters": iters, "config": config.to_json(),
               "init": {"path": "runs/pre/checkpoints/last.pt", "sha256": sha,
                        "iteration": 3000, "variant": "baseline", "seed": 0},
               "train": {"r2r_items": 30, "pool": 10, "share": 0.25}, "eval": ev}
    d = root / name
    d.mkdir()
    (d / "results.json").write_bytes(orjson.dumps(results))
    (d / "log.jsonl").write_bytes(b"".join(orjson.dumps(r) + b"\n" for r in log))
    return d


FREE = ("val_unseen", "per-free", "SR")
BASED = ("val_unseen", "per-based", "SR")
# val_unseen SR by seed, hand-picked
BASELINE = {0: (30.0, 20.0), 1: (32.0, 21.0), 2: (34.0, 25.0)}
PROPER = {0: (31.0, 22.0), 1: (31.0, 24.0), 2: (36.0, 27.0)}


@pytest.fixture
def runs(tmp_path):
    dirs = []
    for variant, table in (("baseline", BASELINE), ("proper", PROPER)):
        for seed, (free, based) in table.items():
            dirs.append(make_run(tmp_path, f"{variant}-{seed}", variant, seed,
                                 {FREE: free, BASED: based}))
    # non-progressive of seeds 0 and 3: only seed 0 has a baseline partner
    for seed in (0, 3):
        dirs.append(make_run(tmp_path, f"np-{seed}", "non-progressive", seed, {FREE: 40.0}))
    # a baseline from another checkpoint: its own configuration, paired with nothing
    dirs.append(make_run(tmp_path, "other-0", "baseline", 0, {FREE: 90.0}, sha=SHA_B))
    return dirs


def report(*args):
    return CliRunner().invoke(cli, ["train-report", *map(str, args)])


def test_t_quantile_against_tables():
    assert t_quantile(0.975, 2) == pytest.approx(T2, abs=1e-9)
    assert t_quantile(0.975, 4) == pytest.approx(2.776445105, abs=1e-8)
    assert t_quantile(0.95, 9) == pytest.approx(1.833112933, abs=1e-8)


def test_mean_sd_and_paired_interval_by_hand(runs):
    r = report(*runs, "--table", "seeds", "--format", "json")
    assert r.exit_code == 0, r.output
    groups = {g["label"]: g for g in orjson.loads(r.stdout)["seeds"]["groups"]}
    assert list(groups) == [f"baseline (init={SHA_A[:8]})", f"baseline (init={SHA_B[:8]})",
                            "non-progressive", "proper"]
    base, proper = groups[f"baseline (init={SHA_A[:8]})"], groups["proper"]
    assert base["seeds"] == [0, 1, 2] and base["runs"] == ["baseline-0", "baseline-1",
                                                           "baseline-2"]
    cell = base["cells"]["val_unseen per-free SR"]
    assert cell["values"] == [30.0, 32.0, 34.0] and cell["mean"] == 32.0 and cell["sd"] == 2.0
    cell = proper["cells"]["val_unseen per-free SR"]
    # mean 98 / 3; deviations -5/3, -5/3, 10/3: variance (25 + 25 + 100) / 9 / 2 = 25 / 3
    assert cell["mean"] == pytest.approx(98 / 3) and cell["sd"] == pytest.approx(math.sqrt(25 / 3))
    assert proper["baseline"] == f"baseline (init={SHA_A[:8]})"
    # per-free: differences 1, -1, 2; mean 2/3; sd sqrt(((1/3)^2 + (5/3)^2 + (4/3)^2) / 2)
    p = proper["paired"]["val_unseen per-free SR"]
    assert p["seeds"] == [0, 1, 2] and p["diffs"] == [1.0, -1.0, 2.0]
    sd = math.sqrt(7 / 3)
    assert p["mean"] == pytest.approx(2 / 3) and p["sd"] == pytest.approx(sd)
    half = T2 * sd / math.sqrt(3)
    assert p["ci"] == pytest.approx([2 / 3 - half, 2 / 3 + half])
    assert p["ci"] == pytest.approx([-3.12791, 4.46124], abs=1e-5)
    # per-based: differences 2, 3, 2; sd sqrt(1/3); half-width t * sqrt(1/3) / sqrt(3) = t / 3
    p = proper["paired"]["val_unseen per-based SR"]
    assert p["diffs"] == [2.0, 3.0, 2.0] and p["mean"] == pytest.approx(7 / 3)
    assert p["ci"] == pytest.approx([7 / 3 - T2 / 3, 7 / 3 + T2 / 3])
    # one pair only: a mean difference, no interval
    p = groups["non-progressive"]["paired"]["val_unseen per-free SR"]
    assert p["seeds"] == [0] and p["mean"] == 10.0 and p["ci"] is None  # 40 - 30
    assert groups[f"baseline (init={SHA_B[:8]})"]["paired"] is None


def test_seeds_tables_in_markdown(runs):
    r = report(*runs, "--table", "seeds")
    assert r.exit_code == 0, r.output
    out = r.stdout
    # columns: val_seen NE, SR, SPL, val_unseen NE, SR, SPL
    assert (f"| baseline (init={SHA_A[:8]}) | Per-free | 3 | 10.00 ± 0.00 | 10.00 ± 0.00 | "
            "10.00 ± 0.00 | 10.00 ± 0.00 | 32.00 ± 2.00 | 10.00 ± 0.00 |") in out
    assert ("| proper | Per-based | 0 / 1 / 2 | 10.00 / 10.00 / 10.00 | 10.00 / 10.00 / 10.00 | "
            "10.00 / 10.00 / 10.00 | 10.00 / 10.00 / 10.00 | 22.00 / 24.00 / 27.00 | "
            "10.00 / 10.00 / 10.00 |") in out
    assert (f"| proper - baseline (init={SHA_A[:8]}) | Per-based | 3 | +0.00 [+0.00, +0.00] | "
            "+0.00 [+0.00, +0.00] | +0.00 [+0.00, +0.00] | +0.00 [+0.00, +0.00] | "
            "+2.33 [+0.90, +3.77] | +0.00 [+0.00, +0.00] |") in out
    assert "| non-progressive - baseline (init=aaaaaaaa) | Per-free | 1 |" in out
    assert "+10.00 (n = 1)" in out
    assert (f"| proper | 0 / 1 / 2 | 100 | pre at iteration 3000 (sha256 {SHA_A[:8]}) | 0.2 | 1 "
            "| 1 | 0.1 | iteration 1 | 0.5 | 8 |") in out
    assert "t = 4.30 for 3 seeds" in out


def test_knobs_tell_configurations_apart(tmp_path):
    dirs = [make_run(tmp_path, "b0", "baseline", 0, {}),
            make_run(tmp_path, "p0", "proper", 0, {}),
            make_run(tmp_path, "w0", "proper", 0, {}, contrastive_warmup=50, tau=0.5)]
    groups = orjson.loads(report(*dirs, "--table", "seeds", "--format", "json").stdout)
    labels = [g["label"] for g in groups["seeds"]["groups"]]
    assert labels == ["baseline", "proper (contrastive_warmup=0, tau=0.1)",
                      "proper (contrastive_warmup=50, tau=0.5)"]
    # both pair with the one baseline: the variant's knobs are not part of the pairing
    assert all(g["baseline"] == "baseline" for g in groups["seeds"]["groups"][1:])
    out = report(*dirs, "--table", "seeds").stdout
    assert "| 0.1 | iteration 1 |" in out and "| 0.5 | iteration 51 |" in out


def test_the_same_configuration_and_seed_twice_is_an_error(tmp_path):
    a = make_run(tmp_path, "a", "proper", 1, {})
    b = make_run(tmp_path, "b", "proper", 1, {})
    r = report(a, b)
    assert r.exit_code == 1
    assert r.stderr == ("Error: runs a, b have one configuration and the same seed 1 - pass "
                        "each run once\n")


def curve(values):
    """Log records with a periodic validation: ``(iter, pool, per-free SPL)`` each."""
    return [{"iter": it, "pool": pool,
             "val": {"val_unseen": {"per-free": {"NE": 5.0, "SR": 50.0, "SPL": spl},
                                    "per-based": {"NE": 6.0, "SR": 40.0, "SPL": spl - 5}}}}
            for it, pool, spl in values]


@pytest.mark.slow  # drawing a figure twice: make test-fast leaves it out
@pytest.mark.parametrize("suffix", ["png", "svg"])
def test_the_figure_is_deterministic(tmp_path, suffix):
    dirs = [make_run(tmp_path, f"p{s}", "proper", s, {}, log=curve([(10, 5, 30.0 + s),
                                                                     (20, 15, 35.0 + s)]))
            for s in (0, 1)]
    dirs.append(make_run(tmp_path, "b0", "baseline", 0, {}))
    out = [tmp_path / f"a.{suffix}", tmp_path / f"b.{suffix}"]
    for f in out:
        r = report(*dirs, "--table", "4", "--plot", f)
        assert r.exit_code == 0, r.output
    assert out[0].read_bytes() == out[1].read_bytes()
    if suffix == "svg":
        svg = out[0].read_text()
        assert "proper (2 seeds)" in svg and "baseline (1 seeds)" in svg
        assert "perturbed share of the training data (%)" in svg
    else:
        assert out[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_figure_names_its_formats(tmp_path):
    d = make_run(tmp_path, "b0", "baseline", 0, {})
    r = report(d, "--plot", tmp_path / "fig.gif")
    assert r.exit_code == 1
    assert r.stderr == (f"Error: '{tmp_path / 'fig.gif'}': the file name must end in .png, .svg "
                        "or .pdf\n")


@pytest.mark.parametrize("name, what", [("results.json", "results file"), ("log.jsonl", "run log")])
@pytest.mark.parametrize("make, kind", [(os.mkfifo, "a named pipe"), (os.mkdir, "a folder")])
def test_run_files_that_are_no_file_are_one_line_unread(tmp_path, make, kind, name, what):
    """A pipe (which a plain read would wait on for ever) or a folder in place of a run's
    results.json, or of the log.jsonl that --plot reads: one line naming it, exit 1."""
    run = make_run(tmp_path, "r", "baseline", 0, {})
    (run / name).unlink()
    make(run / name)
    plot = ["--plot", tmp_path / "f.svg"] if name == "log.jsonl" else []  # only it reads the log
    with no_hang():
        r = report(run, *plot)
    assert (r.exit_code, r.stderr) == (
        1, f"Error: {run / name}: not a regular file ({kind}) - the {what} must be one\n")
