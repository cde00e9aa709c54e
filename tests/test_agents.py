"""PP-R2R inside the real code of EnvDrop, Recurrent-VLN-BERT and HAMT, with the real simulator.

Each codebase is copied from ``../shared/peers/`` to a temporary folder, its patch
(``docs/agents/*.diff``) is applied with ``git apply``, its model modules are stubbed (a
one-parameter network each), its agent is made by its own ``__init__``, and its own
environment, teacher, ``make_equiv_action`` and evaluator run on the real MatterSim (built by
``make mattersim``) over PP-R2R val_unseen episodes of a few scans and the R2R episodes of the
same paths, mixed in the same batches, for as many steps as the codebase's rollout runs. At
every step the offered candidates must be the navigable neighbours of the episode's graph (none
missing, none extra); the teacher must never walk a deleted edge and must reach the goal within
the patched rollout's episode length; the codebase's evaluator must equal ``pp-r2r eval`` (its
default, ``--invalid-moves refuse``) on the same trajectories: the teacher's, a random
walker's, and the original R2R path of each PP-R2R episode, through its deleted edge.
The nDTW rewards of Recurrent-VLN-BERT and HAMT must be ``pp-r2r eval``'s nDTW on the episode's
graph. The
unpatched code (only made to run on a v0.2 build; Recurrent-VLN-BERT under networkx 2, which its
``nx.from_numpy_matrix`` needs) must fail these checks; the patched code passes them under
networkx 2 as under 3. HAMT's agent is made from its own parser
(``--features vitbase``, as its run scripts pass). DUET, whose source may not be copied into a
test, is run only where ``$PP_R2R_DUET_SRC`` gives a checkout: its own teacher-forcing target on
every revisiting path of the same episodes.

Each run is a subprocess (``python tests/test_agents.py CODEBASE WORK DATA OUT``): the
codebases share module names (``env``, ``utils``, ``agent``), MatterSim's navigation graph is one
per process, and the stubs must not leak into other tests.
"""

import json
import os
import random
import shutil
import subprocess
import sys
import types
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PEERS = ROOT.parent / "shared" / "peers"
CODEBASES = {
    # name: (peers folder, source folder inside it, diff)
    "envdrop": ("R2R-EnvDrop", "r2r_src", "envdrop.diff"),
    "recurrent-vln-bert": ("Recurrent-VLN-BERT", "r2r_src", "recurrent-vln-bert.diff"),
    "hamt": ("VLN-HAMT", "finetune_src", "hamt.diff"),
}
SCANS = ("8194nk5LbLH", "pLe4wQe7qrG")
"""The two val_unseen scans with the fewest PP-R2R episodes (26 and 28 with --radius none)."""
BATCH = 16
FEATURE_SIZE = 8


# ----------------------------------------------------------------------------------------------
# The run inside a subprocess: the codebase's own code, step by step.

def _install_mattersim_v01() -> None:
    """Unpatched EnvDrop/VLN-BERT ``import MatterSim`` for the v0.1 API: give them the shim
    (the only change made to the unpatched code, so that it runs on a v0.2 build)."""
    import MatterSim as real

    from pp_r2r.adapters import SimulatorV01

    shim = types.ModuleType("MatterSim")
    shim.Simulator = lambda: SimulatorV01(real.Simulator())
    sys.modules["MatterSim"] = shim


def _filter_inside_the_cache(env_py: Path) -> None:
    """The pitfall: the patch's candidate filter moved *inside* ``make_candidate``, before its
    ``buffered_state_dict`` cache (keyed by scan and viewpoint, shared by every episode)."""
    text = env_py.read_bytes().decode().replace("\r\n", "\n")
    for old, new in (
        ("            # PP-R2R: after make_candidate's cache (shared by every episode), never "
         "inside it\n            candidate = adapters.filter_candidates(item, "
         "state.location.viewpointId, candidate)\n", ""),
        ("state.location.viewpointId, state.viewIndex)\n",
         "state.location.viewpointId, state.viewIndex, item)\n"),
        ("def make_candidate(self, feature, scanId, viewpointId, viewId):",
         "def make_candidate(self, feature, scanId, viewpointId, viewId, item=None):"),
        ("            candidate = list(adj_dict.values())\n",
         "            candidate = adapters.filter_candidates(item, viewpointId, "
         "list(adj_dict.values()))\n"),
    ):
        assert old in text, old
        text = text.replace(old, new, 1)
    env_py.write_text(text)


def _stub(*names: str) -> None:
    for name in names:
        sys.modules[name] = types.ModuleType(name)


def _stub_models(module: str, *classes: str) -> None:
    """``module`` with each of ``classes`` a network of one parameter (what the agents'
    ``__init__`` needs of a model: ``.cuda()`` and ``.parameters()`` for its optimizer)."""
    import torch

    class Net(torch.nn.Module):
        def __init__(self, *args, **kwargs):
            super().__init__()
            self.weight = torch.nn.Parameter(torch.zeros(1))

    _stub(module)
    for name in classes:
        setattr(sys.modules[module], name, Net)


class _Tokenizer:
    """What EnvDrop's agent asks of its tokenizer when it is made."""

    def vocab_size(self) -> int:
        return 4


def _setup(codebase: str, work: Path, data: dict, patched: bool, leaky: bool = False):
    """Copy, patch and import the codebase; return ``(env, agent, evaluate, step)``."""
    import numpy as np
    import torch

    torch.Tensor.cuda = lambda self, *a, **k: self  # no GPU: the tensors stay on the CPU
    torch.nn.Module.cuda = lambda self, *a, **k: self
    folder, src, diff = CODEBASES[codebase]
    repo = work / folder
    shutil.copytree(PEERS / folder, repo)
    if patched:
        subprocess.run(["git", "apply", str(ROOT / "docs" / "agents" / diff)], cwd=repo,
                       check=True)
    if leaky:
        _filter_inside_the_cache(repo / src / ("r2r/env.py" if codebase == "hamt" else "env.py"))
    conn = Path(data["connectivity"])
    os.chdir(repo)
    sys.path.insert(0, str(repo / src))
    sys.argv = ["train.py"]
    split = "val_unseen"
    if codebase in ("envdrop", "recurrent-vln-bert"):
        (repo / "connectivity").symlink_to(conn)
        # where each loads R2R_{split}.json from
        folder = repo / ("tasks/R2R/data" if codebase == "envdrop" else "data")
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copy(data["split"], folder / "R2R_val_unseen.json")
        if not patched:
            _install_mattersim_v01()
        if codebase == "envdrop":
            _stub_models("model", "EncoderLSTM", "AttnDecoderLSTM", "Critic")
        else:
            _stub_models("model_OSCAR", "VLNBERT", "Critic")
            _stub_models("model_PREVALENT", "VLNBERT", "Critic")
            # the scans of its nDTW reward (ndtw_initialize, in the agent's __init__)
            (folder / "id_paths.json").write_text(json.dumps({str(k): [s] for k, s in
                                                              enumerate(data["viewpoints"])}))
        import agent as agent_mod
        import env as env_mod
        import eval as eval_mod

        features = {f"{s}_{v}": np.zeros((36, FEATURE_SIZE), np.float32)
                    for s, vps in data["viewpoints"].items() for v in vps}
        tok = _BertTokenizer() if codebase == "recurrent-vln-bert" else None
        env = env_mod.R2RBatch(features if codebase == "envdrop" else None, batch_size=BATCH,
                               splits=[split], tokenizer=tok)
        agent = agent_mod.Seq2SeqAgent(env, "", tok or _Tokenizer(), agent_mod.args.maxAction)
        evaluation = eval_mod.Evaluation([split], None, None)
        return env, agent, lambda preds: _score_r2r(evaluation, preds), lambda t: env._get_obs()
    _stub("h5py", "jsonlines")
    _stub_models("models.model_HAMT", "VLNBertCMT", "Critic")
    from r2r.agent_cmt import Seq2SeqCMTAgent
    from r2r.data_utils import construct_instrs
    from r2r.env import R2RBatch
    from r2r.parser import parse_args

    instr_data = construct_instrs(data["annotations"], "r2r", [split])
    env = R2RBatch(_Features(), instr_data, str(conn), batch_size=BATCH, name="val_unseen")
    # its run scripts' --features (the parser's default has no file), its other defaults
    sys.argv = ["main.py", "--output_dir", str(work / "output"), "--features", "vitbase"]
    agent = Seq2SeqCMTAgent(parse_args(), env, rank=0)
    return env, agent, lambda preds: _score_hamt(env, preds), lambda t: env._get_obs(t=t)


class _Features:
    """HAMT's image feature store, without images."""

    def get_image_feature(self, scan, viewpoint):
        import numpy as np

        return np.zeros((36, FEATURE_SIZE), np.float32)


class _BertTokenizer:
    """What Recurrent-VLN-BERT's R2RBatch asks of its BERT tokenizer."""

    def tokenize(self, text):
        return text.lower().split()

    def convert_tokens_to_ids(self, tokens):
        return [len(t) for t in tokens]


def _score_r2r(evaluation, preds) -> dict:
    """EnvDrop's / VLN-BERT's ``Evaluation.score``, per instruction."""
    _, scores = evaluation.score(preds)
    out = {}
    ids = [p["instr_id"] for p in preds]
    for k, iid in enumerate(ids):
        ne, tl, sp = (scores[n][k] for n in ("nav_errors", "trajectory_lengths",
                                             "shortest_lengths"))
        out[iid] = {"nav_error": ne, "oracle_error": scores["oracle_errors"][k],
                    "trajectory_length": tl, "success": float(ne < 3.0),
                    "spl": float(ne < 3.0) * sp / max(sp, tl, 0.01)}
    return out


def _score_hamt(env, preds) -> dict:
    """HAMT's ``eval_metrics``, per instruction (its SPL is on the reference's length)."""
    _, m = env.eval_metrics(preds)
    names = {"nav_error": "nav_error", "oracle_error": "oracle_error",
             "trajectory_lengths": "trajectory_length", "success": "success",
             "spl": "spl_gt", "nDTW": "ndtw", "SDTW": "sdtw", "CLS": "cls"}
    return {iid: {ours: float(m[theirs][k]) for theirs, ours in names.items()}
            for k, iid in enumerate(m["instr_id"])}


def _teacher_actions(agent, obs, ended) -> tuple[list[int], list[bool]]:
    """The codebase's ``_teacher_action``, slot by slot (so that one slot's assertion does
    not hide the others): ``-1`` for stop or ended, and which slots crashed."""
    actions, crashed = [], []
    for ob, done in zip(obs, ended):
        try:
            a = int(agent._teacher_action([ob], [done])[0])
        except AssertionError:  # its teacher's target is not among the candidates
            actions.append(-1)
            crashed.append(True)
            continue
        actions.append(-1 if done or a < 0 or a == len(ob["candidate"]) else a)
        crashed.append(False)
    return actions, crashed


def _random_actions(rng, obs, ended, t) -> list[int]:
    return [-1 if done or (t > 0 and rng.random() < 0.2) else rng.randrange(len(ob["candidate"]))
            for ob, done in zip(obs, ended)]


def episode_len(codebase: str, env, agent) -> int:
    """The steps the codebase's rollout runs: its own episode length (EnvDrop's and
    Recurrent-VLN-BERT's ``episode_len``, HAMT's ``--max_action_len``), or the longer
    ``pp_episode_len`` of the split where the patch sets one (the patched rollouts' ``max``)."""
    own = agent.args.max_action_len if codebase == "hamt" else agent.episode_len
    return max(own, getattr(env, "pp_episode_len", 0))


def _ndtw_reward(codebase: str, env, agent, ob: dict, path: list) -> float:
    """The nDTW reward of ``path`` as the codebase's rollout computes it. Recurrent-VLN-BERT:
    the patched ``pp_graphs.ndtw(ob['pp_item'], path)``, the stock ``ndtw_criterion``; HAMT: its
    ``cal_dtw`` over ``ob['shortest_distances']`` (patched) or the scan's table (stock)."""
    if codebase == "recurrent-vln-bert":
        if "pp_item" in ob:
            return env.pp_graphs.ndtw(ob["pp_item"], path)
        return float(agent.ndtw_criterion[ob["scan"]](path, ob["gt_path"], metric="ndtw"))
    from r2r.eval_utils import cal_dtw

    distances = ob.get("shortest_distances", env.shortest_distances[ob["scan"]])
    return float(cal_dtw(distances, path, ob["gt_path"])["nDTW"])


def _rewards(codebase: str, env, agent, batch, obs, traj, report: dict) -> None:
    """The nDTW reward at the end of each episode (Recurrent-VLN-BERT, HAMT: EnvDrop has none)."""
    if codebase == "envdrop":
        return
    for item, ob, tr in zip(batch, obs, traj):
        if item["instr_id"] in report["ndtw_reward"]:  # a batch that wrapped round the split
            continue
        path = [s[0] for s in tr["path"]]
        report["ndtw_reward"][item["instr_id"]] = _ndtw_reward(codebase, env, agent, ob, path)


def _run(codebase, env, agent, observe, policy: str) -> dict:
    """Every episode of the split once, batch by batch, for as many steps as the codebase's
    rollout runs (:func:`episode_len`); the checks and the trajectories."""
    from pp_r2r.adapters import is_blocked
    from pp_r2r.core.navigation import NavEnv
    from pp_r2r.io.connectivity import ConnectivityStore

    nav = NavEnv(ConnectivityStore("connectivity" if codebase != "hamt" else env.connectivity_dir))
    rng = random.Random(7)
    report = {"steps": 0, "missing": 0, "extra": 0, "teacher_crashes": 0,
              "deleted_edge_moves": 0, "not_reached": 0, "trajectories": {},
              "episode_len": episode_len(codebase, env, agent), "ndtw_reward": {}}
    env.reset_epoch()
    items = {x["instr_id"]: x for x in env.data}
    while len(report["trajectories"]) < len(items):
        obs = env.reset()
        batch = list(env.batch)
        traj = [{"path": [(ob["viewpoint"], ob["heading"], ob["elevation"])]} for ob in obs]
        ended = [False] * len(obs)
        for t in range(report["episode_len"]):
            for ob, item, done in zip(obs, batch, ended):
                if done:
                    continue
                offered = {c["viewpointId"] for c in ob["candidate"]}
                graph = set(nav.episode(item).neighbours(ob["viewpoint"]))
                report["missing"] += len(graph - offered)
                report["extra"] += len(offered - graph)
                report["steps"] += 1
            if policy == "teacher":
                actions, crashed = _teacher_actions(agent, obs, ended)
                report["teacher_crashes"] += sum(c and not d for c, d in zip(crashed, ended))
            else:
                actions = _random_actions(rng, obs, ended, t)
            before = [ob["viewpoint"] for ob in obs]
            if codebase == "hamt":
                agent.make_equiv_action(actions, obs, traj)
            else:
                agent.make_equiv_action(actions, obs, None, traj)
            obs = observe(t + 1)
            for i, (a, ob, item) in enumerate(zip(before, obs, batch)):
                report["deleted_edge_moves"] += is_blocked(item, a, ob["viewpoint"])
                ended[i] = ended[i] or actions[i] == -1
            if all(ended):
                break
        _rewards(codebase, env, agent, batch, obs, traj, report)
        for item, ob, tr in zip(batch, obs, traj):
            if item["instr_id"] in report["trajectories"]:
                continue
            if policy == "teacher" and ob["viewpoint"] != item["path"][-1]:
                report["not_reached"] += 1
            report["trajectories"][item["instr_id"]] = [list(s) for s in tr["path"]]
    return report


def harness(codebase: str, work: Path, data_file: Path, out: Path, mode: str) -> None:
    """The subprocess: run the codebase's code (``mode``: ``patched``, ``stock`` or ``leaky``,
    the patch with its filter inside the cache) and write what it did to ``out``."""
    data = json.loads(data_file.read_text())
    sys.path.insert(0, str(ROOT))
    env, agent, evaluate, observe = _setup(codebase, work, data, mode != "stock",
                                           mode == "leaky")
    result = {}
    for policy in ("teacher", "random"):
        report = _run(codebase, env, agent, observe, policy)
        preds = [{"instr_id": k, "trajectory": v} for k, v in report["trajectories"].items()]
        report["scores"] = evaluate(preds)
        result[policy] = report
    # the original R2R path of each PP-R2R episode, through its deleted edge (and each R2R
    # episode's path: the evaluators score every instruction of the split)
    walks = {x["instr_id"]: [[v, 0.0, 0.0] for v in x.get("original_path", x["path"])]
             for x in env.data}
    result["walk"] = {"trajectories": walks, "scores": evaluate(
        [{"instr_id": k, "trajectory": v} for k, v in walks.items()])}
    result["networkx"] = sys.modules["networkx"].__version__
    out.write_text(json.dumps(result))


# ----------------------------------------------------------------------------------------------
# The tests.

import pytest  # noqa: E402
from test_adapters_py36 import networkx2_python  # noqa: E402,F401 (a fixture)

pytestmark = [pytest.mark.realdata, pytest.mark.agents]


@pytest.fixture(scope="module")
def agent_data(real_data, mattersim, tmp_path_factory):
    """The real PP-R2R val_unseen (--radius none) of :data:`SCANS` and the R2R episodes of the
    same paths in one split file, its ``_enc`` twin for HAMT, and the run's ``data.json``."""
    from pp_r2r.builder import build_dataset
    from pp_r2r.io.annotations import parse_annotation_arg

    tmp = tmp_path_factory.mktemp("agents")
    r2r = real_data / "R2R" / "R2R_val_unseen.json"
    ds = build_dataset(real_data / "connectivity", [parse_annotation_arg(str(r2r))], tmp / "out",
                       radius="none").directory
    pp = [e for e in json.loads((ds / "R2R_val_unseen.json").read_text()) if e["scan"] in SCANS]
    free = [e for e in json.loads(r2r.read_text()) if e["scan"] in SCANS]
    assert {e["original_path_id"] for e in pp} <= {e["path_id"] for e in free}
    data = tmp / "data"
    data.mkdir()
    split = data / "R2R_val_unseen.json"
    split.write_text(json.dumps(pp + free))
    # HAMT reads R2R_val_unseen_enc.json: the R2R file with its encodings (made up here: the
    # models are stubs), and PP-R2R's made by `pp-r2r export --to r2r-enc` from it
    from pp_r2r.export import export

    base = [dict(e, instr_encodings=[[101, len(i), 102] for i in e["instructions"]])
            for e in json.loads(r2r.read_text())]
    (tmp / "R2R_val_unseen_enc.json").write_text(json.dumps(base))
    export(ds, "r2r-enc", tmp / "enc", enc=[tmp / "R2R_val_unseen_enc.json"])
    enc = [e for e in json.loads((tmp / "enc" / "R2R_val_unseen_enc.json").read_text())
           if e["scan"] in SCANS] + [e for e in base if e["scan"] in SCANS]
    (data / "R2R_val_unseen_enc.json").write_text(json.dumps(enc))
    conn = real_data / "connectivity"
    viewpoints = {s: [x["image_id"] for x in json.loads((conn / f"{s}_connectivity.json")
                                                         .read_text()) if x["included"]]
                  for s in SCANS}
    spec = tmp / "data.json"
    spec.write_text(json.dumps({"connectivity": str(conn), "split": str(split),
                                "annotations": str(data), "viewpoints": viewpoints}))
    return {"spec": spec, "split": split, "connectivity": conn, "tmp": tmp,
            "num_per_based": len(pp), "num_per_free": len(free)}


_RUNS: dict = {}


def _harness(agent_data, codebase: str, mode: str, python=None) -> dict:
    """The run of ``codebase`` in ``mode`` (once per session), by ``python`` (default: this
    interpreter)."""
    key = (codebase, mode, str(python))
    if key not in _RUNS:
        work = agent_data["tmp"] / f"{codebase}-{mode}{'-' + str(len(_RUNS)) if python else ''}"
        work.mkdir()
        out = work / "result.json"
        run = subprocess.run([str(python or sys.executable), __file__, codebase, str(work),
                              str(agent_data["spec"]), str(out), mode],
                             capture_output=True, text=True)
        if run.returncode:
            pytest.fail(f"{codebase} ({mode}) failed:\n{run.stderr[-3000:]}")
        _RUNS[key] = json.loads(out.read_text())
    return _RUNS[key]


def _ours(agent_data, report: dict, **options) -> dict:
    """``pp-r2r eval`` (its defaults, or ``options``) of the run's trajectories, per id."""
    from pp_r2r.evaluate import evaluate

    preds = [{"instr_id": k, "trajectory": v} for k, v in report["trajectories"].items()]
    return {r["instr_id"]: r for r in evaluate(agent_data["split"], results=preds,
                                               connectivity=agent_data["connectivity"],
                                               **options).episodes}


def _eval_differences(agent_data, report: dict) -> list[str]:
    """Where the codebase's evaluator and ``pp-r2r eval`` disagree on the same trajectories."""
    ours = _ours(agent_data, report)
    out = []
    for iid, theirs in sorted(report["scores"].items()):
        for name, value in theirs.items():
            if abs(float(ours[iid][name]) - value) > 1e-6:
                out.append(f"{iid} {name}: theirs {value}, pp-r2r eval {ours[iid][name]}")
    return out


@pytest.mark.parametrize("codebase", sorted(CODEBASES))
def test_patched_codebase_never_uses_a_deleted_edge(agent_data, codebase):
    result = _harness(agent_data, codebase, "patched")
    for policy in ("teacher", "random"):
        report = result[policy]
        counts = {k: report[k] for k in ("missing", "extra", "deleted_edge_moves",
                                         "teacher_crashes", "not_reached")}
        assert counts == dict.fromkeys(counts, 0), policy
        assert report["steps"] > len(report["trajectories"])
        assert _eval_differences(agent_data, report) == [], policy
    ids = {k.rsplit("_", 1)[0] for k in result["teacher"]["trajectories"]}
    based = sum(int(i) >= 10**6 for i in ids)  # PP-R2R ids are disjoint from R2R's
    assert (based, len(ids) - based) == (agent_data["num_per_based"], agent_data["num_per_free"])


@pytest.mark.parametrize("codebase", sorted(CODEBASES))
def test_patched_codebase_runs_the_same_under_networkx_2(agent_data, codebase, networkx2_python):
    """The codebases' own environments hold networkx 2: the patched code, its agent made by its
    own ``__init__``, passes the same checks there, with the same trajectories and scores."""
    result = _harness(agent_data, codebase, "patched", networkx2_python)
    same = _harness(agent_data, codebase, "patched")
    assert (result["networkx"], same["networkx"][0]) == ("2.8.8", "3")
    for policy in ("teacher", "random", "walk"):
        assert result[policy]["trajectories"] == same[policy]["trajectories"], policy
        theirs, ours = result[policy]["scores"], same[policy]["scores"]
        assert theirs.keys() == ours.keys()
        assert all(theirs[k] == pytest.approx(ours[k]) for k in ours), policy
    assert result["teacher"]["not_reached"] == result["teacher"]["deleted_edge_moves"] == 0


@pytest.mark.parametrize("codebase", sorted(CODEBASES))
def test_patched_evaluator_refuses_a_walk_through_the_deleted_edge(agent_data, codebase):
    """The original R2R path of each PP-R2R episode reaches the goal through the deleted edge:
    ``pp-r2r eval --invalid-moves count`` scores it a success everywhere; the patched evaluator
    refuses the move, as ``pp-r2r eval`` does by default, and agrees with it on every field."""
    walk = _harness(agent_data, codebase, "patched")["walk"]
    assert _eval_differences(agent_data, walk) == []
    based = [k for k in walk["trajectories"] if int(k.rsplit("_", 1)[0]) >= 10**6]
    assert len(based) == sum(len(e["instructions"]) for e in json.loads(
        agent_data["split"].read_text()) if "perturbation" in e)
    counted = _ours(agent_data, walk, invalid_moves="count")
    assert all(counted[k]["success"] for k in based)
    theirs = [walk["scores"][k]["nav_error"] < 3.0 for k in based]
    assert 0 < theirs.count(False)


@pytest.mark.parametrize("codebase", sorted(CODEBASES))
def test_patched_episode_length_fits_every_path_of_the_split(agent_data, codebase, request):
    """The patched rollout runs the split's longest path and its stop (the teacher then reaches
    every goal: the first test); the stock rollout its own default."""
    longest = max(len(e["path"]) - 1 for e in json.loads(agent_data["split"].read_text()))
    own = 20 if codebase == "envdrop" else 15  # --maxAction, --max_action_len defaults
    assert _harness(agent_data, codebase, "patched")["teacher"]["episode_len"] == max(
        own, longest + 1)
    assert _harness(agent_data, codebase, "stock", _stock_python(request, codebase))[
        "teacher"]["episode_len"] == own


@pytest.mark.parametrize("codebase", ["hamt", "recurrent-vln-bert"])
def test_ndtw_reward_is_taken_on_the_episode_graph(agent_data, codebase, request):
    """The rollout's nDTW reward, as the patch computes it, is ``pp-r2r eval``'s nDTW of the
    same walk; the stock one (the scan's whole graph; Recurrent-VLN-BERT's counts each edge as
    1) is not, on some walks."""
    random_walk = _harness(agent_data, codebase, "patched")["random"]
    ours = _ours(agent_data, random_walk)
    assert random_walk["ndtw_reward"].keys() == ours.keys()
    assert all(abs(v - ours[k]["ndtw"]) < 1e-9 for k, v in random_walk["ndtw_reward"].items())
    stock = _harness(agent_data, codebase, "stock", _stock_python(request, codebase))["random"]
    ours = _ours(agent_data, stock, invalid_moves="count")
    assert any(abs(v - ours[k]["ndtw"]) > 1e-6 for k, v in stock["ndtw_reward"].items())


def _stock_python(request, codebase: str):
    """The interpreter of a stock run: Recurrent-VLN-BERT's agent needs networkx 2 (its
    ``nx.from_numpy_matrix``, which networkx 3 removed), the others run in this environment."""
    if codebase != "recurrent-vln-bert":
        return None
    return request.getfixturevalue("networkx2_python")


@pytest.mark.parametrize("codebase", sorted(CODEBASES))
def test_stock_codebase_fails_the_same_checks(agent_data, codebase, request):
    result = _harness(agent_data, codebase, "stock", _stock_python(request, codebase))
    teacher, walker = result["teacher"], result["random"]
    assert teacher["extra"] > 0 and walker["extra"] > 0  # the deleted edges are offered
    assert teacher["missing"] == 0
    if codebase != "hamt":  # their shortest-path teacher walks the deleted edge
        assert teacher["deleted_edge_moves"] > 0
    assert walker["deleted_edge_moves"] > 0
    # its evaluator measures on the scan's whole graph
    assert _eval_differences(agent_data, walker) != []



def test_a_filter_inside_the_candidate_cache_leaks_across_episodes(agent_data):
    """The pitfall docs/agents/README.md describes, on EnvDrop's real code: a neighbour one
    episode deletes stays missing for every later episode at that viewpoint (and the teacher's
    target may then not be among the candidates: its assertion fails), and a deleted edge is
    offered wherever another episode filled the cache first."""
    result = _harness(agent_data, "envdrop", "leaky")["teacher"]
    assert result["missing"] > 0 and result["teacher_crashes"] > 0 and result["extra"] > 0


# ----------------------------------------------------------------------------------------------
# DUET's teacher forcing (B1), through its own _teacher_action_r4r where its source is given.


def _duet_agent_class(repo: Path):
    """DUET's ``GMapNavAgent`` from ``repo``'s ``map_nav_src/r2r/agent.py``, its imports that
    the teacher does not use stubbed (models, line_profiler, the distributed helpers)."""
    import importlib.util

    import torch

    torch.Tensor.cuda = lambda self, *a, **k: self
    names = ("line_profiler", "utils", "utils.distributed", "utils.ops", "models",
             "models.graph_utils", "models.model", "models.ops", "r2r", "r2r.agent_base",
             "r2r.eval_utils")
    saved = {n: sys.modules.get(n) for n in names}
    _stub(*names)
    for module, attrs in (("utils.distributed", ["is_default_gpu"]),
                          ("utils.ops", ["pad_tensors", "gen_seq_masks"]),
                          ("models.graph_utils", ["GraphMap"]),
                          ("models.model", ["VLNBert", "Critic"]),
                          ("models.ops", ["pad_tensors_wgrad"]), ("r2r.eval_utils", ["cal_dtw"])):
        for a in attrs:
            setattr(sys.modules[module], a, None)
    sys.modules["r2r.agent_base"].Seq2SeqAgent = type("Seq2SeqAgent", (), {})
    try:
        spec = importlib.util.spec_from_file_location("r2r.agent",
                                                      repo / "map_nav_src/r2r/agent.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    finally:
        for n, m in saved.items():
            if m is None:
                sys.modules.pop(n, None)
            else:
                sys.modules[n] = m
    return mod.GMapNavAgent


def _duet_teacher_walk(agent, graphs, item, full_graph: bool) -> tuple:
    """Teacher forcing on ``item`` as DUET's rollout does it: its map is the visited nodes and
    their neighbours on the episode's graph; with ``--enc_full_graph`` the visited ones are in
    ``vpids`` and masked, without it left out. ``(masked targets, reached the goal)``."""
    path, paths = item["path"], graphs.paths(item)
    here, visited, masked = path[0], [path[0]], 0
    agent.pp_path_pos = [0]
    for t in range(2 * len(path)):
        mapped = {v for u in visited for v in paths[u] if len(paths[u][v]) == 2}
        unvisited = sorted(mapped - set(visited))
        vpids = [None] + (visited if full_graph else []) + unvisited
        masks = [0] + ([1] * len(visited) if full_graph else []) + [0] * len(unvisited)
        ob = {"viewpoint": here, "gt_path": path, "scan": item["scan"]}
        a = int(agent._teacher_action_r4r([ob], [vpids], [False], visited_masks=[masks],
                                          imitation_learning=True, t=t)[0])
        masked += masks[a]
        if a == 0:
            break
        here = vpids[a]
        visited.append(here)
    return masked, here == path[-1]


def test_duet_teacher_targets_a_node_it_can_choose_on_revisiting_paths(agent_data, tmp_path):
    """B1: on the PP-R2R paths that revisit a viewpoint, DUET's stock teacher-forcing target is
    a masked node with ``--enc_full_graph`` (an infinite imitation loss) and is missing without
    it (the episode stops short); the patched target is never masked and reaches every goal."""
    source = os.environ.get("PP_R2R_DUET_SRC")
    if not source:
        pytest.skip("the VLN-DUET source is not here: set PP_R2R_DUET_SRC to a checkout of "
                    "github.com/cshizhe/VLN-DUET at commit 93e8b23")
    from pp_r2r.adapters import EpisodeGraphs

    patched = tmp_path / "VLN-DUET"
    shutil.copytree(source, patched, ignore=shutil.ignore_patterns(".git"))
    subprocess.run(["git", "apply", str(ROOT / "docs/agents/duet.diff")], cwd=patched, check=True)
    graphs = EpisodeGraphs(agent_data["connectivity"])
    items = [e for e in json.loads(agent_data["split"].read_text())
             if len(set(e["path"])) < len(e["path"])]
    assert items
    for repo, stock in ((Path(source), True), (patched, False)):
        cls = _duet_agent_class(repo)
        agent = cls.__new__(cls)  # the teacher needs only its args
        agent.args = types.SimpleNamespace(ignoreid=-100)
        full = [_duet_teacher_walk(agent, graphs, e, True) for e in items]
        left_out = [_duet_teacher_walk(agent, graphs, e, False) for e in items]
        if stock:
            assert sum(m for m, _ in full) > 0 and not any(r for _, r in left_out)
        else:
            assert all(m == 0 and r for m, r in full + left_out)


if __name__ == "__main__":
    harness(sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3]), Path(sys.argv[4]), sys.argv[5])
