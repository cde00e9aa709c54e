"""PROPER in EnvDrop's and Recurrent-VLN-BERT's own training loops, with the real simulator.

Each codebase is copied from ``../shared/peers/`` to a temporary folder, its environment patch
(``docs/agents/<name>.diff``) and then its PROPER patch (``docs/agents/<name>-proper.diff``) are
applied, and its own ``train.py`` runs the paper's two stages on a PP-R2R train subset of two
val_unseen scans (R2R and PP-R2R entries of the same paths), with image features made up at the
shape the codebase reads (a feature file for every viewpoint of those scans): the baseline as
the codebase trains it, then ``--proper`` from its checkpoint for 20 iterations followed by the
codebase's own validation, then its ``validlistener`` from the checkpoint stage 2 wrote.

Each run is a subprocess (``python tests/test_agents_proper.py CODEBASE REPO REPORT ARGS...``)
that stands in for what this machine lacks, in its own process only: ``.cuda()`` is a no-op and
``.cpu()`` a copy (as from a GPU); byte masks of ``masked_fill_`` become bool and
``base64.decodestring`` is ``decodebytes`` (the codebases predate torch 2 and Python 3.9);
``tensorboardX`` records nothing; Recurrent-VLN-BERT gets the BERT pieces it loads from
elsewhere (:func:`_recurrent_vln_bert`). It watches the codebase from outside: every
observation of a perturbed episode (a PP-R2R entry or a pool item) is checked against the
episode's graph (its candidates are the graph's neighbours, no deleted edge among them), and
every item the pool takes in must come from a rollout that followed its ground truth through
the deleted step, and be trained on only in a later iteration.
"""

import base64
import importlib.util
import json
import math
import os
import re
import runpy
import shutil
import subprocess
import sys
import types
from pathlib import Path

from test_agents import CODEBASES, PEERS, ROOT, SCANS

FEATURE_SIZE = 2048
"""The width of the ResNet-152 features both codebases read (36 views of each viewpoint)."""
ITERATIONS = 20
TINY = {
    # the smallest model each codebase's own flags give; a horizon over the subset's longest
    # path (11 moves)
    "envdrop": ["--rnnDim", "32", "--wemb", "16", "--aemb", "8", "--angleFeatSize", "4",
                "--maxAction", "15", "--batchSize", "8", "--feedback", "sample",
                "--mlWeight", "0.2"],
    # no size flags: the model's size is set where its pretrained weights would load (below)
    "recurrent-vln-bert": ["--vlnbert", "prevalent", "--angleFeatSize", "4", "--maxInput", "40",
                           "--maxAction", "15", "--batchSize", "8", "--feedback", "sample",
                           "--mlWeight", "0.2"],
}
LAYOUT = {
    # where each reads its split files and its features
    "envdrop": ("tasks/R2R/data", "img_features/ResNet-152-imagenet.tsv"),
    "recurrent-vln-bert": ("data", "img_features/ResNet-152-places365.tsv"),
}
PROPER = ["--proper", "--properPoolShare", "0.25", "--properPlan", "1.0"]
"""Stage 2's PROPER flags: two pool rows in a batch of 8, a planned step for every R2R row."""


# ----------------------------------------------------------------------------------------------
# The run inside a subprocess.

def _stand_ins() -> None:
    import torch

    torch.set_num_threads(1)
    torch.Tensor.cuda = lambda self, *a, **k: self
    torch.nn.Module.cuda = lambda self, *a, **k: self
    to_cpu = torch.Tensor.cpu
    torch.Tensor.cpu = lambda self, *a, **k: to_cpu(self, *a, **k).clone()
    fill = torch.Tensor.masked_fill_
    torch.Tensor.masked_fill_ = lambda self, mask, value: fill(
        self, mask.bool() if mask.dtype == torch.uint8 else mask, value)
    if not hasattr(base64, "decodestring"):
        base64.decodestring = base64.decodebytes
    board = types.ModuleType("tensorboardX")
    board.SummaryWriter = type("SummaryWriter", (), {
        "__init__": lambda self, *a, **k: None, "add_scalar": lambda self, *a, **k: None})
    sys.modules["tensorboardX"] = board


def _words(data: Path, split_sentence) -> list:
    words = set()
    for split in ("train", "val_seen", "val_unseen"):
        for entry in json.loads((data / f"R2R_{split}.json").read_text()):
            for text in entry["instructions"]:
                words.update(split_sentence(text))
    return sorted(words)


def _envdrop(repo: Path) -> None:
    """The vocabularies EnvDrop's loader reads, from its own tokenizer's words."""
    from utils import Tokenizer, base_vocab

    data = repo / "tasks" / "R2R" / "data"
    vocab = "".join(w + "\n" for w in list(base_vocab) + _words(data, Tokenizer.split_sentence))
    for name in ("train_vocab.txt", "trainval_vocab.txt"):
        (data / name).write_text(vocab)


def _recurrent_vln_bert(repo: Path) -> None:
    """What Recurrent-VLN-BERT loads from elsewhere: ``transformers.pytorch_transformers``
    (Oscar's copy of pytorch-transformers 1.1.0, here the PyPI one; boto3 and the tokenizers'
    extra packages are not needed for BERT), the BERT tokenizer (a vocabulary of the split
    files' words) and the pretrained PREVALENT weights: its own ``VLNBert`` is built from a
    one-layer config instead (hidden size 768, which its critic assumes)."""
    for name in ("boto3", "botocore", "botocore.exceptions", "botocore.config", "sacremoses",
                 "sentencepiece"):
        sys.modules.setdefault(name, types.ModuleType(name))
    sys.modules["botocore.exceptions"].ClientError = Exception
    sys.modules["botocore.config"].Config = object
    import pytorch_transformers
    import pytorch_transformers.modeling_bert
    from pytorch_transformers import BertConfig, BertTokenizer

    shim = types.ModuleType("transformers")
    shim.pytorch_transformers = pytorch_transformers
    sys.modules["transformers"] = shim
    for name in [n for n in sys.modules if n.split(".")[0] == "pytorch_transformers"]:
        sys.modules["transformers." + name] = sys.modules[name]
    import vlnbert.vlnbert_init as init

    basic = BertTokenizer.__init__.__globals__["BasicTokenizer"](do_lower_case=True)
    words = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]"] + _words(repo / "data", basic.tokenize)
    vocab = repo / "bert_vocab.txt"
    vocab.write_text("".join(w + "\n" for w in words))

    def models(args, config=None):
        from vlnbert.vlnbert_PREVALENT import VLNBert

        full = os.environ.get("PP_R2R_BENCH") == "full"  # PREVALENT's size, for the benchmark
        cfg = BertConfig(len(words), hidden_size=768, num_hidden_layers=12 if full else 1,
                         num_attention_heads=12, intermediate_size=3072 if full else 256)
        cfg.img_feature_dim, cfg.img_feature_type = FEATURE_SIZE + args.angle_feat_size, ""
        cfg.vl_layers, cfg.la_layers = (4, 9) if full else (1, 1)
        return VLNBert(cfg)

    init.get_tokenizer = lambda args: BertTokenizer(str(vocab), do_lower_case=True)
    init.get_vlnbert_models = models


def _watch(report: dict) -> None:
    """Check every observation of a perturbed episode; record what the pool takes in."""
    import env as env_mod
    from pp_r2r import proper
    from pp_r2r.adapters import is_blocked
    from pp_r2r.core.navigation import NavEnv
    from pp_r2r.io.connectivity import ConnectivityStore

    nav = NavEnv(ConnectivityStore("connectivity"))
    pool_ids = set()
    get_obs = env_mod.R2RBatch._get_obs

    def observed(self, *a, **k):
        obs = get_obs(self, *a, **k)
        for item, ob in zip(self.batch, obs):
            if "perturbation" not in item:
                continue
            offered = {c["viewpointId"] for c in ob["candidate"]}
            graph = set(nav.episode(item).neighbours(ob["viewpoint"]))
            report["perturbed_steps"] += 1
            report["pool_steps"] += item["instr_id"] in pool_ids
            report["missing"] += len(graph - offered)
            report["extra"] += len(offered - graph)
            report["deleted_offered"] += sum(is_blocked(item, ob["viewpoint"], v)
                                             for v in offered)
        return obs

    collect, commit, sample = (proper.ProgressivePool.collect, proper.ProgressivePool.commit,
                               proper.ProgressivePool.sample)

    def collected(self, item, trajectory, iteration, plan):
        taken = collect(self, item, trajectory, iteration, plan)
        if taken:
            t, ref = plan.step, item.entry["path"]
            report["collected"].append({
                "instr_id": self._pending[-1][0].instr_id, "commits": report["commits"],
                "followed": list(trajectory[: t + 2]) == list(ref[: t + 2])})
        return taken

    def committed(self):
        report["commits"] += 1
        return commit(self)

    def sampled(self, *a, **k):
        items = sample(self, *a, **k)
        for it in items:
            pool_ids.add(it.instr_id)
            report["sampled"].append({"instr_id": it.instr_id, "commits": report["commits"]})
        return items

    env_mod.R2RBatch._get_obs = observed
    proper.ProgressivePool.collect = collected
    proper.ProgressivePool.commit = committed
    proper.ProgressivePool.sample = sampled


def _timers(report: dict, out: Path) -> None:
    """CPU seconds of each training iteration (``train(1)`` at a time), and of the pool's own
    work in it: planning, matching and perturbing by Algorithm 1, the intra-negatives' items,
    the sample selection, the pool's bookkeeping; the process's peak resident memory. The
    process ends after the iterations, with the report written (no validation: the benchmark
    times training only)."""
    import resource
    import time

    import agent as agent_mod
    import proper_loop
    from pp_r2r import proper

    report["iterations"], report["pool_seconds"] = [], []

    def timed(owner, name):
        inner = getattr(owner, name)

        def wrapper(*a, **k):
            t = time.process_time()
            try:
                return inner(*a, **k)
            finally:
                report["pool_seconds"][-1] += time.process_time() - t
        setattr(owner, name, wrapper)

    for name in ("plan", "collect", "commit", "sample"):
        timed(proper.ProgressivePool, name)
    for name in ("select_samples", "item_from_instruction"):
        timed(proper, name)
    timed(proper_loop.ProperLoop, "_intra")
    train = agent_mod.Seq2SeqAgent.train

    def one_at_a_time(self, n_iters, **k):
        for _ in range(n_iters):
            report["pool_seconds"].append(0.0)
            t = time.process_time()
            train(self, 1, **k)
            report["iterations"].append(time.process_time() - t)
        report["max_rss_kib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        out.write_text(json.dumps(report))
        os._exit(0)
    agent_mod.Seq2SeqAgent.train = one_at_a_time


def harness(codebase: str, repo: Path, out: Path, args: list) -> None:
    """The subprocess: the codebase's ``train.py`` with ``args``, watched; the report to
    ``out``."""
    _stand_ins()
    src = repo / CODEBASES[codebase][1]
    os.chdir(repo)
    sys.path[:0] = [str(src), str(ROOT)]
    sys.argv = ["train.py"] + args
    report = {"perturbed_steps": 0, "pool_steps": 0, "missing": 0, "extra": 0,
              "deleted_offered": 0, "commits": 0, "collected": [], "sampled": []}
    (_envdrop if codebase == "envdrop" else _recurrent_vln_bert)(repo)
    _watch(report)
    if os.environ.get("PP_R2R_BENCH"):
        _timers(report, out)
    runpy.run_path(str(src / "train.py"), run_name="__main__")
    out.write_text(json.dumps(report))


# ----------------------------------------------------------------------------------------------
# The tests.

import pytest  # noqa: E402

pytestmark = [pytest.mark.realdata, pytest.mark.agents, pytest.mark.slow]


def pp_entries(real_data: Path, tmp: Path) -> dict:
    """The real PP-R2R val_unseen (``--radius none``) and R2R entries of :data:`SCANS`."""
    from pp_r2r.builder import build_dataset
    from pp_r2r.io.annotations import parse_annotation_arg

    r2r = real_data / "R2R" / "R2R_val_unseen.json"
    ds = build_dataset(real_data / "connectivity", [parse_annotation_arg(str(r2r))], tmp,
                       radius="none").directory
    pp = [e for e in json.loads((ds / "R2R_val_unseen.json").read_text()) if e["scan"] in SCANS]
    free = [e for e in json.loads(r2r.read_text()) if e["scan"] in SCANS]
    return {"pp": pp, "free": free, "connectivity": real_data / "connectivity"}


@pytest.fixture(scope="module")
def entries(real_data, mattersim, tmp_path_factory):
    return pp_entries(real_data, tmp_path_factory.mktemp("proper-build"))


def _features(conn: Path, path: Path) -> None:
    """A ResNet-152 feature file (tsv, base64 float32, 36 views) for every viewpoint of
    :data:`SCANS`, made up."""
    import numpy as np

    rng = np.random.default_rng(0)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w") as f:
        for scan in SCANS:
            for x in json.loads((conn / f"{scan}_connectivity.json").read_text()):
                if x["included"]:
                    feat = rng.random((36, FEATURE_SIZE), dtype=np.float32)
                    f.write("\t".join([scan, x["image_id"], "640", "480", "60",
                                       base64.b64encode(feat.tobytes()).decode()]) + "\n")


def _checkout(codebase: str, work: Path) -> Path:
    """The peer copied to ``work``, its environment patch and then its PROPER patch applied."""
    folder, _, diff = CODEBASES[codebase]
    repo = work / folder
    shutil.copytree(PEERS / folder, repo)
    for name in (diff, diff.replace(".diff", "-proper.diff")):
        subprocess.run(["git", "apply", str(ROOT / "docs" / "agents" / name)], cwd=repo,
                       check=True)
    return repo


def setup_codebase(codebase: str, entries: dict, work: Path, train: int = 6) -> Path:
    """The patched codebase in ``work`` with its split files (a train subset of ``train`` R2R
    and ``train`` PP-R2R entries), its made-up features and the connectivity it reads."""
    repo = _checkout(codebase, work)
    folder, features = LAYOUT[codebase]
    data = repo / folder
    data.mkdir(parents=True)
    free, pp = entries["free"], entries["pp"]
    splits = {"train": free[:train] + pp[:train], "val_unseen": free[6:9] + pp[6:9],
              "val_seen": free[9:11], "val_train_seen": free[:2]}
    for split, rows in splits.items():
        (data / f"R2R_{split}.json").write_text(json.dumps(rows))
    # Recurrent-VLN-BERT's nDTW reward: the scan of each path id
    (data / "id_paths.json").write_text(json.dumps(
        {str(e["path_id"]): [e["scan"]] + e["path"] for e in free + pp}))
    (repo / "logs").mkdir()
    (repo / "connectivity").symlink_to(entries["connectivity"])
    _features(entries["connectivity"], repo / features)
    return repo


def _run(codebase: str, repo: Path, name: str, args: list) -> tuple:
    out = repo / f"report-{name}.json"
    run = subprocess.run([sys.executable, __file__, codebase, str(repo), str(out), "--name",
                          name] + args, capture_output=True, text=True,
                         env=dict(os.environ, OMP_NUM_THREADS="1"))
    if run.returncode:
        pytest.fail(f"{codebase} {name} failed:\n{run.stdout[-2000:]}\n{run.stderr[-3000:]}")
    return run.stdout, json.loads(out.read_text())


_RUNS: dict = {}


def _stages(codebase: str, entries: dict, tmp_path_factory) -> dict:
    """Stage 1 (the baseline, 2 iterations), stage 2 (``--proper`` from its checkpoint) and
    ``validlistener`` from stage 2's checkpoint."""
    if (codebase == "recurrent-vln-bert" and not os.environ.get("CI")
            and importlib.util.find_spec("pytorch_transformers") is None):
        pytest.skip("Recurrent-VLN-BERT needs pytorch-transformers (pp-r2r's agents extra)")
    if codebase not in _RUNS:
        repo = setup_codebase(codebase, entries, tmp_path_factory.mktemp(codebase))
        tiny = TINY[codebase]
        base = _run(codebase, repo, "base", ["--train", "listener", "--iters", "2"] + tiny)
        ckpt = repo / "snap" / "base" / "state_dict" / "LAST_iter0"
        proper = _run(codebase, repo, "proper", ["--train", "listener", "--iters",
                                                 str(ITERATIONS), "--load", str(ckpt)]
                      + tiny + PROPER)
        last = repo / "snap" / "proper" / "state_dict" / "LAST_iter0"
        valid = _run(codebase, repo, "valid", ["--train", "validlistener", "--load",
                                               str(last)] + tiny)
        _RUNS[codebase] = {"repo": repo, "base": base, "proper": proper, "valid": valid,
                           "checkpoint": last}
    return _RUNS[codebase]


PROPER_LINE = re.compile(r"PROPER iter (\d+): pool (\d+) \(\+(\d+)\), perturbed share "
                         r"(\S+), perturbed rows (\S+), L_f (\S+), L_p (\S+)")


@pytest.mark.parametrize("codebase", sorted(TINY))
def test_proper_diff_applies_to_the_patched_pinned_commit_without_offsets(tmp_path, codebase):
    folder, _, diff = CODEBASES[codebase]
    repo = tmp_path / folder
    shutil.copytree(PEERS / folder, repo)
    subprocess.run(["git", "apply", str(ROOT / "docs" / "agents" / diff)], cwd=repo, check=True)
    proper = ROOT / "docs" / "agents" / diff.replace(".diff", "-proper.diff")
    run = subprocess.run(["patch", "--dry-run", "-p1", "-i", str(proper)], cwd=repo,
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stdout
    assert not re.search(r"offset|fuzz|FAILED", run.stdout, re.I), run.stdout


@pytest.mark.parametrize("codebase", sorted(TINY))
def test_proper_loop_the_diff_adds_runs_on_python_36(tmp_path, codebase):
    """``r2r_src/proper_loop.py`` runs in the codebase's own environment (Python 3.6)."""
    diff = (ROOT / "docs" / "agents" / CODEBASES[codebase][2].replace(".diff", "-proper.diff"))
    text = diff.read_text().split("+++ b/r2r_src/proper_loop.py\n", 1)[1]
    body = text.split("\ndiff --git", 1)[0].split("\n")[1:]  # after the @@ line
    source = tmp_path / "proper_loop.py"
    source.write_text("".join(line[1:] + "\n" for line in body if line.startswith("+")))
    vermin = Path(sys.executable).parent / "vermin"
    run = subprocess.run([str(vermin), "-q", "--no-tips", "--violations", "-t=3.6-",
                          str(source)], capture_output=True, text=True)
    assert run.returncode == 0 and not run.stdout.strip(), run.stdout + run.stderr
    compile(source.read_text(), str(source), "exec")


@pytest.mark.parametrize("codebase", sorted(TINY))
def test_proper_trains_in_the_codebases_own_loop(entries, tmp_path_factory, codebase):
    runs = _stages(codebase, entries, tmp_path_factory)
    stdout, report = runs["proper"]
    lines = PROPER_LINE.findall(stdout)
    assert lines, stdout[-2000:]
    it, pool, added, share, rows, l_f, l_p = lines[-1]
    assert int(it) == ITERATIONS and report["commits"] == ITERATIONS
    # L_f and L_p logged and finite, over batches that held perturbed rows
    assert math.isfinite(float(l_f)) and math.isfinite(float(l_p)) and float(rows) > 0
    # the pool filled, from GT-matched rollouts only, each item trained on in a later iteration
    assert int(pool) > 0 and int(added) == int(pool)
    assert abs(float(share) - int(pool) / (int(pool) + 36)) < 1e-4  # 12 entries x 3 instructions
    assert report["collected"] and all(c["followed"] for c in report["collected"])
    assert len({c["instr_id"] for c in report["collected"]}) == int(pool)
    first = {}
    for c in report["collected"]:
        first.setdefault(c["instr_id"], c["commits"])
    assert report["sampled"] and all(s["commits"] > first[s["instr_id"]]
                                     for s in report["sampled"])
    # every perturbed episode, pool items included, ran on its own graph
    assert report["perturbed_steps"] > 0 and report["pool_steps"] > 0
    assert (report["missing"], report["extra"], report["deleted_offered"]) == (0, 0, 0)
    # its own validation ran after training
    assert re.search(r"val_unseen , nav_error: [\d.]+", stdout)


@pytest.mark.parametrize("codebase", sorted(TINY))
def test_proper_checkpoint_is_written_and_reloaded(entries, tmp_path_factory, codebase):
    import torch

    runs = _stages(codebase, entries, tmp_path_factory)
    state = torch.load(runs["checkpoint"], map_location="cpu", weights_only=False)
    models = {"envdrop": {"encoder", "decoder", "critic"},
              "recurrent-vln-bert": {"vln_bert", "critic"}}[codebase]
    assert models <= set(state) and all(state[m]["state_dict"] for m in models)
    stdout, _ = runs["valid"]
    assert f"from {runs['checkpoint']}" in stdout
    assert re.search(r"Env name: val_unseen, nav_error: [\d.]+", stdout), stdout[-2000:]


if __name__ == "__main__":
    harness(sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3]), sys.argv[4:])
