"""Checkpoints of a run: what ``--init`` starts from and ``--resume`` continues from.

A checkpoint (``torch.save`` of a dict, read back with ``weights_only=True``) holds

* ``model``, ``optimizer``: the agent's and Adam's state dicts;
* ``agent``: the :class:`~pp_r2r.train.model.AgentConfig`; ``vocab``: the vocabulary's tokens
  in id order (a checkpoint is usable on its own: ``--init`` checks it against the run's);
* ``iteration``: the iterations done; ``config``: the run's :class:`TrainConfig`;
* ``state``: everything else the next iteration depends on - the numpy generator of the loop
  (pool sampling, planned perturbations, intra-negatives), the torch generator of the sampled
  rollouts, torch's global generator (dropout), the pool of Algorithm 2 (each item as the
  R2R instruction and the deleted step it was made from, and how it came in), and the training
  seconds so far.

A run resumed from its checkpoint at iteration ``n`` therefore computes iteration ``n + 1`` as an
uninterrupted run does: same weights, same log (``tests/test_train.py`` checks it).
The file is written to a temporary name and renamed, so a run stopped while saving keeps its
previous checkpoint.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from pp_r2r.errors import TrainError
from pp_r2r.io.jsonio import file_sha256

__all__ = ["FORMAT", "Init", "checkpoint_path", "save_checkpoint", "load_checkpoint",
           "read_init", "vocab_problem"]

FORMAT = "pp-r2r-train-checkpoint/2"


def checkpoint_path(path: str | os.PathLike) -> Path:
    """A checkpoint file, or a run directory's ``checkpoints/last.pt``."""
    p = Path(path)
    return p / "checkpoints" / "last.pt" if p.is_dir() else p


def save_checkpoint(torch, path: Path, payload: dict) -> Path:
    """Write ``payload`` (plus the format tag) atomically to ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".incomplete")
    torch.save({"format": FORMAT, **payload}, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(torch, path: str | os.PathLike, device="cpu") -> dict:
    """The dict of a checkpoint written by :func:`save_checkpoint`.

    Raises
    ------
    TrainError
        No such file, or not a pp-r2r checkpoint.
    """
    p = checkpoint_path(path)
    if not p.is_file():
        raise TrainError(f"{p}: no such checkpoint - pass a .pt file or the directory of a run "
                         "that has checkpoints/last.pt")
    try:
        state = torch.load(p, map_location=device, weights_only=True)
    except Exception as err:  # torch raises many kinds for a bad file
        raise TrainError(f"{p}: not a checkpoint of pp-r2r train: {err}") from err
    if not isinstance(state, dict) or "model" not in state or "agent" not in state:
        raise TrainError(f"{p}: not a checkpoint of pp-r2r train (no model or agent)")
    return state


@dataclass(frozen=True)
class Init:
    """The checkpoint a run starts from, as ``config.json`` records it."""

    path: Path
    sha256: str
    iteration: int
    variant: str | None
    seed: int | None
    state: dict

    def to_json(self) -> dict:
        return {"path": str(self.path), "sha256": self.sha256, "iteration": self.iteration,
                "variant": self.variant, "seed": self.seed}


def read_init(torch, path: str | os.PathLike, device="cpu") -> Init:
    """The checkpoint of ``--init``, with its SHA-256 (runs fine-tuned from the same file pair
    up in ``train-report``)."""
    p = checkpoint_path(path)
    state = load_checkpoint(torch, p, device)
    config = state.get("config") or {}
    return Init(p, file_sha256(p)[1], int(state.get("iteration", 0)), config.get("variant"),
                config.get("seed"), state)


def vocab_problem(saved: list[str] | None, ours: list[str]) -> str | None:
    """What differs between a checkpoint's vocabulary and the run's, or ``None``.

    >>> vocab_problem(["<pad>", "<unk>", "go"], ["<pad>", "<unk>", "go"]) is None
    True
    >>> vocab_problem(["<pad>", "<unk>", "go", "left"], ["<pad>", "<unk>", "walk"])
    "4 tokens against the run's 3; first difference at id 2: 'go' against 'walk'"
    """
    if saved is None:
        return "the checkpoint records no vocabulary"
    if list(saved) == list(ours):
        return None
    i = next((k for k, (a, b) in enumerate(zip(saved, ours)) if a != b), min(len(saved),
                                                                             len(ours)))
    a = repr(saved[i]) if i < len(saved) else "(end)"
    b = repr(ours[i]) if i < len(ours) else "(end)"
    return (f"{len(saved)} tokens against the run's {len(ours)}; first difference at id {i}: "
            f"{a} against {b}")
