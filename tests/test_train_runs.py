"""Whole training runs: seeds, fine-tuning from a checkpoint (``--init``), resuming (``--resume``,
Ctrl-C), the contrastive warm-up, datasets with one or several deleted edges, and the
``pp-r2r train`` command."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import orjson
import pytest

torch = pytest.importorskip("torch")

from click.testing import CliRunner  # noqa: E402

from pp_r2r.builder import build_dataset  # noqa: E402
from pp_r2r.cli import cli  # noqa: E402
from pp_r2r.core.ids import parse_instr_id  # noqa: E402
from pp_r2r.errors import TrainError  # noqa: E402
from pp_r2r.io.annotations import parse_annotation_arg  # noqa: E402
from pp_r2r.io.demo import demo_inputs  # noqa: E402
from pp_r2r.io.jsonio import file_sha256, read_entries  # noqa: E402
from pp_r2r.train.loop import Interrupted, TrainConfig, load_agent, train  # noqa: E402
from pp_r2r.train.vocab import Vocab  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TINY = dict(hidden=16, embed=8, batch_size=6, pool_batch_size=3, max_steps=8, min_count=1)
"""A small agent: every test here is about the loop, not about learning."""


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> dict:
    """The bundled demo sample and its PP-R2R, built once, as TrainConfig fields."""
    conn, files = demo_inputs()
    d = build_dataset(conn, files, tmp_path_factory.mktemp("demo"), name="pp_r2r_demo")
    return dict(data=str(d.directory), r2r=str(Path(files[0].path).parent),
                connectivity=str(conn))


def config(demo, **kw) -> TrainConfig:
    return TrainConfig(**{**TINY, **demo, **kw})


def cli_args(demo) -> list[str]:
    out = []
    for k, v in {**TINY, **demo}.items():
        out += [f"--{k.replace('_', '-')}", str(v)]
    return out


def invoke(*args):
    return CliRunner().invoke(cli, [*map(str, args)])


def weights(run_dir, what="model") -> dict:
    return torch.load(Path(run_dir) / "checkpoints" / "last.pt", weights_only=True)[what]


def same_tensors(a, b) -> bool:
    """Equal nested state dicts, tensor for tensor."""
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and torch.equal(a, b)
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same_tensors(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same_tensors(x, y) for x, y in zip(a, b))
    return a == b


def same_run(a: Path, b: Path) -> None:
    """Two runs with the same log, weights, optimizer state, predictions and metrics."""
    assert (a / "log.jsonl").read_bytes() == (b / "log.jsonl").read_bytes()
    assert same_tensors(weights(a), weights(b))
    assert same_tensors(weights(a, "optimizer"), weights(b, "optimizer"))
    for f in sorted((a / "eval").glob("*_predictions.json")):
        assert f.read_bytes() == (b / "eval" / f.name).read_bytes()
    ra, rb = (orjson.loads((d / "results.json").read_bytes()) for d in (a, b))
    assert ra["eval"] == rb["eval"] and ra["train"]["pool"] == rb["train"]["pool"]


# ----------------------------------------------------------------------------- seeds


@pytest.mark.slow  # training runs: make test-fast leaves it out
def test_one_seed_repeats_exactly_and_two_seeds_differ(tmp_path, demo):
    a = train(config(demo, variant="proper", iters=4, seed=7), tmp_path / "a")
    b = train(config(demo, variant="proper", iters=4, seed=7), tmp_path / "b")
    same_run(tmp_path / "a", tmp_path / "b")
    assert a.log == b.log
    c = train(config(demo, variant="proper", iters=4, seed=8), tmp_path / "c")
    assert c.log != a.log
    assert not same_tensors(weights(tmp_path / "a"), weights(tmp_path / "c"))


# --------------------------------------------------------------------------- --init


@pytest.mark.slow  # training runs: make test-fast leaves it out
def test_init_starts_from_exactly_the_saved_weights(tmp_path, demo):
    train(config(demo, variant="baseline", iters=3), tmp_path / "pre")
    saved = torch.load(tmp_path / "pre/checkpoints/last.pt", weights_only=True)
    ft = train(config(demo, variant="proper", iters=0, seed=5, init=str(tmp_path / "pre")),
               tmp_path / "ft")
    assert same_tensors(weights(tmp_path / "ft"), saved["model"])
    fresh = weights(tmp_path / "ft", "optimizer")
    assert fresh["state"] == {}  # weights only: a new Adam
    ckpt = tmp_path / "pre/checkpoints/last.pt"
    recorded = {"path": str(ckpt), "sha256": file_sha256(ckpt)[1], "iteration": 3,
                "variant": "baseline", "seed": 0}
    assert ft.results["init"] == recorded
    assert orjson.loads((tmp_path / "ft/config.json").read_bytes())["init"] == recorded
    # with the optimizer: Adam's moments too, at the run's own learning rate
    train(config(demo, variant="proper", iters=0, init=str(ckpt), init_optimizer=True,
                 lr=5e-4), tmp_path / "ft2")
    opt = weights(tmp_path / "ft2", "optimizer")
    assert same_tensors(opt["state"], saved["optimizer"]["state"])
    assert [g["lr"] for g in opt["param_groups"]] == [5e-4]
    # and the first fine-tuning iteration moves them
    train(config(demo, variant="proper", iters=1, init=str(ckpt)), tmp_path / "ft3")
    assert not same_tensors(weights(tmp_path / "ft3"), saved["model"])


def test_init_refuses_a_checkpoint_that_does_not_fit(tmp_path, demo):
    train(config(demo, variant="baseline", iters=1), tmp_path / "pre")
    ckpt = tmp_path / "pre/checkpoints/last.pt"
    texts = [it for e in read_entries(Path(demo["r2r"]) / "R2R_train.json")
             for it in e["instructions"]]
    theirs, ours = Vocab.build(texts, 1).itos, Vocab.build(texts, 5).itos
    assert len(ours) < len(theirs) and theirs[: len(ours)] == ours  # rarer words at the end
    r = invoke("train", "--out", tmp_path / "x", *cli_args(demo), "--min-count", 5,
               "--init", ckpt)
    assert r.exit_code == 1
    assert r.stderr == (
        f"Error: {ckpt}: the checkpoint's vocabulary differs from this run's ({len(theirs)} "
        f"tokens against the run's {len(ours)}; first difference at id {len(ours)}: "
        f"{theirs[len(ours)]!r} against (end)) - fine-tune on the training split the "
        "checkpoint was trained on, with its --min-count\n")
    with pytest.raises(TrainError, match=r"agent has hidden 16, this run 32 - pass the --hidden"):
        train(config(demo, hidden=32, init=str(ckpt)), tmp_path / "y")
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(TrainError, match="not a checkpoint of pp-r2r train"):
        train(config(demo, init=str(tmp_path / "bad.pt")), tmp_path / "z")
    r = invoke("train", "--out", tmp_path / "w", "--init-optimizer")
    assert r.exit_code == 2 and "init_optimizer needs init" in r.stderr


# ---------------------------------------------------------------- --resume, Ctrl-C


def stop_at(n: int, crash: bool = False):
    """A ``should_stop`` that asks to stop after iteration ``n`` - or, with ``crash``, raises
    KeyboardInterrupt there, as a kill would stop the run (no checkpoint of its own)."""
    calls = []

    def should_stop():
        calls.append(1)
        if len(calls) == n:
            if crash:
                raise KeyboardInterrupt
            return True
        return False

    return should_stop


@pytest.mark.slow  # training runs: make test-fast leaves it out
@pytest.mark.parametrize("variant", ["proper", "non-progressive"])
@pytest.mark.parametrize("crash", [False, True], ids=["stopped", "killed"])
def test_resumed_run_equals_an_uninterrupted_one(tmp_path, demo, variant, crash):
    cfg = config(demo, variant=variant, iters=7, save_every=3, eval_every=2)
    train(cfg, tmp_path / "whole")
    with pytest.raises(KeyboardInterrupt if crash else Interrupted):
        train(cfg, tmp_path / "cut", should_stop=stop_at(5, crash))
    assert not (tmp_path / "cut/results.json").exists()
    assert sum(1 for _ in open(tmp_path / "cut/log.jsonl")) == 5
    resumed = train(cfg, tmp_path / "cut", resume=True)
    assert resumed.resumed_from == (3 if crash else 5)  # the last periodic checkpoint if killed
    same_run(tmp_path / "whole", tmp_path / "cut")
    assert any("val" in r for r in resumed.log)


def test_resume_takes_the_runs_options_and_leaves_a_finished_run(tmp_path, demo):
    cfg = config(demo, variant="baseline", iters=3, save_every=1)
    with pytest.raises(Interrupted):
        train(cfg, tmp_path / "run", should_stop=stop_at(1))
    with pytest.raises(TrainError) as err:
        train(config(demo, variant="baseline", iters=3, save_every=1, lr=0.002),
              tmp_path / "run", resume=True)
    assert str(err.value) == (f"{tmp_path / 'run'}: --resume with other options than the run's "
                              "(lr: 0.001 -> 0.002) - give the options it was started with")
    done = train(cfg, tmp_path / "run", resume=True)
    assert done.resumed_from == 1 and len(done.log) == 3
    again = train(cfg, tmp_path / "run", resume=True)
    assert again.pool is None and again.results == done.results  # finished: left as it is
    fresh = train(cfg, tmp_path / "new", resume=True)  # nothing to resume: started
    assert fresh.resumed_from is None and fresh.log == done.log


def test_a_stop_asked_in_the_last_iteration_leaves_the_evaluation_to_resume(tmp_path, demo):
    cfg = config(demo, variant="baseline", iters=2)
    train(cfg, tmp_path / "whole")
    with pytest.raises(Interrupted) as err:
        train(cfg, tmp_path / "run", should_stop=stop_at(2))  # asked after 1, 2 has no check
    assert (err.value.iteration, err.value.iters) == (2, 2)
    assert not (tmp_path / "run/results.json").exists()
    assert train(cfg, tmp_path / "run", resume=True).resumed_from == 2
    same_run(tmp_path / "whole", tmp_path / "run")


@pytest.mark.slow  # training runs: make test-fast leaves it out
def test_resume_may_change_the_number_of_iterations(tmp_path, demo):
    five = config(demo, variant="proper", iters=5, save_every=1)
    train(five, tmp_path / "whole")
    with pytest.raises(Interrupted):
        train(replace(five, iters=9), tmp_path / "run", should_stop=stop_at(2))
    with pytest.raises(TrainError, match="--iters 1 is below the 2 iterations the run has done"):
        train(replace(five, iters=1), tmp_path / "run", resume=True)
    short = train(replace(five, iters=3), tmp_path / "run", resume=True)  # stop sooner
    assert short.resumed_from == 2 and len(short.log) == 3
    longer = train(five, tmp_path / "run", resume=True)  # a finished run trained on
    assert longer.resumed_from == 3
    same_run(tmp_path / "whole", tmp_path / "run")
    assert orjson.loads((tmp_path / "run/config.json").read_bytes())["config"]["iters"] == 5


@pytest.mark.slow  # make test-fast leaves it out
def test_ctrl_c_keeps_a_checkpoint_and_resume_continues(tmp_path, demo):
    # The run asks for far more iterations than it gets before the signal, so a busy machine
    # cannot let it finish first; the resume then shrinks --iters to a few past the stop.
    run, whole = tmp_path / "run", tmp_path / "whole"
    common = ["train", "--variant", "proper", "--save-every", "1000", *cli_args(demo), "-q"]
    proc = subprocess.Popen([sys.executable, "-m", "pp_r2r", *common, "--iters", "1000000",
                             "--out", str(run)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    log = run / "log.jsonl"
    while not (log.is_file() and log.read_bytes().count(b"\n") >= 3):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.002)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate()
    n = log.read_bytes().count(b"\n")
    assert proc.returncode == 130 and out == ""
    assert err == ("\nStopping after this iteration (Ctrl-C again to stop at once)\n"
                   f"Stopped after iteration {n} of 1000000; checkpoint "
                   f"{run / 'checkpoints' / 'last.pt'} - continue with the same command and "
                   "--resume\n")
    assert n >= 3 and weights(run, "iteration") == n
    iters = ["--iters", str(n + 2)]
    r = invoke(*common, *iters, "--out", run, "--resume")
    assert r.exit_code == 0 and r.stdout == f"{run}\n"
    assert invoke(*common, *iters, "--out", whole).exit_code == 0
    same_run(whole, run)


# --------------------------------------------------------------- contrastive warm-up


def test_proper_during_its_warmup_is_progressive(tmp_path, demo):
    prog = train(config(demo, variant="progressive", iters=3, perturb_prob=1.0), tmp_path / "g")
    warm = train(config(demo, variant="proper", iters=3, perturb_prob=1.0,
                        contrastive_warmup=3), tmp_path / "w")
    assert warm.log == prog.log
    assert same_tensors(weights(tmp_path / "g"), weights(tmp_path / "w"))
    late = train(config(demo, variant="proper", iters=3, perturb_prob=1.0,
                        contrastive_warmup=2), tmp_path / "l")
    assert late.log[:2] == prog.log[:2]
    assert late.log[2]["intra"] > 0 and late.log[2]["lf"] > 0
    assert late.results["config"]["contrastive_warmup"] == 2


# --------------------------------------------------- one or several deleted edges


def house_data(house_inputs, tmp_path, name, **kw) -> dict:
    conn, files = house_inputs
    d = build_dataset(conn, [parse_annotation_arg(str(f)) for f in files], tmp_path / "out",
                      name=name, radius="none", **kw).directory
    return dict(data=str(d), r2r=str(files[0].parent), connectivity=str(conn))


def test_algorithm2_pool_takes_the_datasets_policy(house_inputs, tmp_path):
    inputs = house_data(house_inputs, tmp_path, "replan", gt_policy="replan")
    built = {e["path_id"]: e for e in read_entries(Path(inputs["data"]) / "R2R_train.json")}
    kw = dict(variant="progressive", perturb_prob=1.0, iters=4, batch_size=9, hidden=8)
    result = train(config(inputs, **kw), tmp_path / "run")
    config_json = orjson.loads((tmp_path / "run" / "config.json").read_bytes())
    assert config_json["config"]["gt_policy"] == "replan"  # the manifest's
    assert result.results["config"]["gt_policy"] == "replan"
    assert len(result.pool) > 0
    for it in result.pool.items:
        assert it.entry == built[it.entry["path_id"]]
    # told otherwise, the pool follows the policy given (and the run records it)
    other = train(config(inputs, **kw, gt_policy="local-detour"), tmp_path / "b")
    assert other.results["config"]["gt_policy"] == "local-detour"
    assert all(it.entry["perturbation"]["policy"] == "local-detour" for it in other.pool.items)
    with pytest.raises(ValueError, match="gt_policy must be one of"):
        TrainConfig(gt_policy="nearest")


# House train paths a-b-c-d (steps 0, 1 deletable), e-f-g (steps 0, 1), d-t (none), three
# instructions each; val f-b-c (steps 0, 1). K = 1: two episodes per perturbable path; K = 2:
# one with both steps.
@pytest.mark.parametrize("k, pool, val_per_based", [(1, 4 * 3, 2 * 3), (2, 2 * 3, 1 * 3)])
@pytest.mark.parametrize("variant", ["non-progressive", "proper"])
def test_datasets_of_k_deletions_train_and_evaluate(house_inputs, tmp_path, variant, k, pool,
                                                   val_per_based):
    inputs = house_data(house_inputs, tmp_path, f"k{k}", deletions=k)
    result = train(config(inputs, variant=variant, perturb_prob=1.0, iters=3, hidden=8),
                   tmp_path / "run")
    if variant == "non-progressive":
        # the pool is every train episode, each instruction an item with the episode's steps
        assert len(result.pool) == pool and all(r["perturbed"] == 3 for r in result.log)
        assert all(len(it.steps) == k for it in result.pool.items)
    else:
        # Algorithm 2 cuts one edge per rollout, whatever K: its pool items delete one step
        assert len(result.pool) > 0 and all(isinstance(it.step, int) for it in result.pool.items)
    ev = result.results["eval"]["val_seen"]
    assert ev["per-based"]["num_per_based"] == val_per_based
    for s in ev.values():
        assert s["invalid_moves"]["total"] == 0 and s["deleted_edge_moves"] == 0
    preds = orjson.loads((tmp_path / "run/eval/val_seen_per-based_predictions.json").read_bytes())
    deleted = {e["path_id"]: [set(x) for x in e["perturbation"].get("deleted_edges")
                              or [e["perturbation"]["deleted_edge"]]]
               for e in read_entries(Path(inputs["data"]) / "R2R_val_seen.json")}
    for p in preds:
        path = [v for v, _, _ in p["trajectory"]]
        steps = [{u, v} for u, v in zip(path, path[1:])]
        assert not any(e in steps for e in deleted[int(parse_instr_id(p["instr_id"])[0])])


# ------------------------------------------------------------------------------ CLI


def test_train_and_report_commands(tmp_path, demo):
    run = tmp_path / "run"
    r = invoke("train", "--variant", "baseline", "--iters", 2, "--out", run, *cli_args(demo),
               "-q")
    assert r.exit_code == 0, r.output
    assert r.stdout == f"{run}\n" and r.stderr == ""
    r = invoke("train-report", run, "--table", "4")
    assert r.exit_code == 0
    assert "| run (baseline) | ✗ | Per-based |" in r.stdout
    rows = orjson.loads(invoke("train-report", run, "--table", "8", "--format", "json").stdout)
    assert rows["table8"][0]["Variant"] == "baseline"
    r = invoke("train", "--iters", 2, "--out", run)
    assert r.exit_code == 1
    assert r.stderr == (f"Error: {run} already exists - pass --force to replace the run there, "
                        "or --resume to continue it\n")


def test_train_command_errors(tmp_path):
    r = invoke("train", "--out", tmp_path / "x", "--data", tmp_path)
    assert r.exit_code == 1
    assert r.stderr == (f"Error: {tmp_path}: not a dataset directory (no manifest.json) - pass "
                        "the OUT/NAME/VERSION folder that pp-r2r build wrote, or a split file\n")
    assert not (tmp_path / "x").exists()
    r = invoke("train", "--out", tmp_path / "x", "--hidden", 5)
    assert r.exit_code == 2 and "hidden must be even" in r.stderr
    r = invoke("train-report", tmp_path)
    assert r.exit_code == 1
    assert r.stderr == (f"Error: {tmp_path}: not a run (no results.json) - pass the --out of a "
                        "finished pp-r2r train\n")


def test_the_demo_sample_is_built_into_the_run(tmp_path):
    run = tmp_path / "run"
    r = invoke("train", "--variant", "progressive", "--iters", 1, "--out", run, "--min-count", 1,
               "--gt-policy", "replan", "--hidden", 8, "-q")
    assert r.exit_code == 0, r.output
    recorded = orjson.loads((run / "config.json").read_bytes())
    assert recorded["config"]["gt_policy"] == "replan" and recorded["sources"]["demo"]
    assert recorded["sources"]["dataset"] == str(run / "data" / "pp_r2r_demo" / "1.0.0")
    r = invoke("train", "--out", tmp_path / "x", "--gt-policy", "nearest")
    assert r.exit_code == 2 and "'nearest' is not one of" in r.stderr


def test_seeds_in_one_command_and_the_default_out(tmp_path, demo, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = invoke("train", "--iters", 2, "--seeds", "3,4", *cli_args(demo), "-q")
    assert r.exit_code == 0, r.output
    assert r.stdout == "runs/proper-seed3\nruns/proper-seed4\n"
    r = invoke("train", "--iters", 2, "--seed", 4, "--out", "alone", *cli_args(demo), "-q")
    assert r.exit_code == 0, r.output
    alone = Path("alone/log.jsonl").read_bytes()
    assert alone == Path("runs/proper-seed4/log.jsonl").read_bytes()
    assert alone != Path("runs/proper-seed3/log.jsonl").read_bytes()
    r = invoke("train", "--seeds", "1,2", "--out", tmp_path / "x")
    assert r.exit_code == 2
    assert r.stderr.endswith("Error: --out must contain {seed} when --seeds names several, "
                             "e.g. runs/{variant}-seed{seed}\n")
    r = invoke("train", "--seeds", "1,2", "--seed", "1")
    assert r.exit_code == 2 and r.stderr.endswith("Error: give --seed or --seeds, not both\n")
    r = invoke("train", "--seeds", "1,x")
    assert r.exit_code == 2 and "'1,x' is not a comma-separated list of integers" in r.stderr


LOSS_LINE = re.compile(r"^  (L_IL|L_RL|L_f |L_p |L   ) (-?\d+\.\d{3}) -> (-?\d+\.\d{3})  \(",
                       re.M)


def test_the_summary_shows_each_averaged_term(tmp_path, demo):
    r = invoke("train", "--iters", 10, "--out", tmp_path / "run", *cli_args(demo))
    assert r.exit_code == 0, r.output
    res = orjson.loads((tmp_path / "run/results.json").read_bytes())["train"]
    assert "training losses, mean of iterations 1-2 -> 9-10" in r.stderr
    got = {m[0].strip(): (float(m[1]), float(m[2])) for m in LOSS_LINE.findall(r.stderr)}
    assert set(got) == {"L_IL", "L_RL", "L_f", "L_p", "L"}
    for label, key in (("L_IL", "il"), ("L_RL", "rl"), ("L_f", "lf"), ("L_p", "lp"),
                       ("L", "loss")):
        assert got[label] == (round(res["first"][key], 3), round(res["last"][key], 3))
    log = [orjson.loads(x) for x in (tmp_path / "run/log.jsonl").read_bytes().splitlines()]
    assert res["first"]["il"] == pytest.approx(sum(x["il"] for x in log[:2]) / 2)


@pytest.mark.slow  # make test-fast leaves it out
def test_the_docs_demo_lowers_the_imitation_loss_it_prints(tmp_path, monkeypatch):
    """docs/training.md says the 50-iteration demo lowers L_IL: true of what it prints."""
    doc = (ROOT / "docs" / "training.md").read_text()
    command = "pp-r2r train --iters 50 --out runs/demo"
    assert f"\n{command}\n" in doc and "lowers the imitation loss `L_IL`" in doc
    monkeypatch.chdir(tmp_path)
    r = invoke(*command.split()[1:])
    assert r.exit_code == 0, r.output
    got = {m[0].strip(): (float(m[1]), float(m[2])) for m in LOSS_LINE.findall(r.stderr)}
    first, last = got["L_IL"]
    assert last < first
