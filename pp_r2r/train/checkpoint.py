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
import pickle
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from pp_r2r.errors import InputError, TrainError
from pp_r2r.io.files import LIMITS, open_user_file, show_path
from pp_r2r.io.jsonio import file_sha256

__all__ = ["FORMAT", "Init", "checkpoint_path", "save_checkpoint", "load_checkpoint",
           "read_init", "vocab_problem", "check_archive"]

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


INFLATE_RATIO = 4
"""A checkpoint's zip members may declare at most this many times the file's size in all
(``torch.save`` stores them uncompressed: a ratio of 1), and never more than the size bound:
an archive that would inflate to gigabytes is refused from its directory, before torch reads
it."""

_NOT_OURS = "pass a .pt file or the directory of a run that has checkpoints/last.pt"


def check_archive(f: BinaryIO, path: Path, size: int,
                  limit: int = LIMITS["checkpoint"]) -> None:
    """Refuse, with one line naming ``path``, a file (``f``, open) that is not the zip archive
    ``torch.save`` writes, or one whose members declare more than ``INFLATE_RATIO`` times
    ``size`` (or ``limit``) bytes in all. Only the zip's directory is read."""
    try:
        with zipfile.ZipFile(f) as z:
            declared = sum(i.file_size for i in z.infolist())
            count = len(z.infolist())
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError):
        raise TrainError(f"{show_path(path)}: not a checkpoint of pp-r2r train (not the zip "
                         f"archive torch.save writes) - {_NOT_OURS}") from None
    bound = min(limit, max(INFLATE_RATIO * size, 1 << 20))
    if declared > bound:
        raise TrainError(f"{show_path(path)}: not a checkpoint of pp-r2r train: its {count} "
                         f"members would inflate to {declared} bytes, more than the {bound} "
                         f"bytes allowed for a {size}-byte file - it is not read")


def load_checkpoint(torch, path: str | os.PathLike, device="cpu") -> dict:
    """The dict of a checkpoint written by :func:`save_checkpoint`.

    The file must be a regular file of at most ``LIMITS["checkpoint"]`` bytes (a named pipe or a
    device is refused unread), a zip archive that does not inflate past its bound
    (:func:`check_archive`), and is then read with ``torch.load(weights_only=True)``: tensors
    and plain data only, never code.

    Raises
    ------
    TrainError
        One line of our own naming the file: no such file, not a regular file, too large, not
        a pp-r2r checkpoint (torch's own message is not shown).
    """
    p = checkpoint_path(path)
    try:
        with open_user_file(p, "checkpoint", LIMITS["checkpoint"],
                            f" - {_NOT_OURS}") as (f, size):
            check_archive(f, p, size)
            f.seek(0)
            state = _torch_load(torch, f, p, device)
    except InputError as err:
        raise TrainError(str(err)) from None
    if not isinstance(state, dict) or "model" not in state or "agent" not in state:
        raise TrainError(f"{show_path(p)}: not a checkpoint of pp-r2r train (no model or agent)")
    return state


def _torch_load(torch, f: BinaryIO, p: Path, device) -> object:
    """``torch.load(f, weights_only=True)``, its failures one line of our own naming ``p``."""
    try:
        return torch.load(f, map_location=device, weights_only=True)
    except pickle.UnpicklingError:
        raise TrainError(f"{show_path(p)}: not a checkpoint of pp-r2r train: it holds objects "
                         "other than tensors and plain data, which are never loaded") from None
    except Exception:  # torch raises many kinds for a bad file; its text is not ours to show
        raise TrainError(f"{show_path(p)}: not a checkpoint of pp-r2r train (torch cannot read "
                         f"it: a damaged or foreign file) - {_NOT_OURS}") from None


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
