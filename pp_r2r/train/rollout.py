"""Teacher-forced, sampled and greedy rollouts of the agent, with the perturbation of Section C.2.

**Perturbation during a rollout.** When the agent at ``c_t`` picks the move to ``c_{t+1}`` along
the deleted edge of a per-based episode, or along a planned cut of Algorithm 2
(:mod:`pp_r2r.proper.pool`), the edge is cut (:meth:`~pp_r2r.train.env.NavBatch.cut`), the
original action is masked and the alternative ``a'_t`` is

* sampled from the agent's action distribution renormalised without it, in a sampled rollout
  (Section D.1);
* the best remaining action, in a greedy rollout (evaluation).

Sampling first from the whole distribution and resampling after the mask gives each action the
probability ``p(a) / (1 - p(blocked))`` - the masked distribution - so the log-probability and
entropy that A2C uses are those of the masked distribution, and the teacher's cross-entropy is
taken on it too (the teacher never takes a deleted edge).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from pp_r2r.train.env import STOP, CutEvent, NavBatch
from pp_r2r.train.model import Instructions, Seq2SeqAgent
from pp_r2r.train.vocab import Vocab

__all__ = [
    "TeacherResult",
    "SampleResult",
    "GreedyResult",
    "InstructionEncoder",
    "teacher_rollout",
    "sample_rollout",
    "greedy_rollout",
]

NEG_INF = float("-inf")


class InstructionEncoder:
    """Token ids of instructions (cached) and their encoding, shared by the sequences that use
    the same instruction."""

    def __init__(self, vocab: Vocab, device: torch.device | str = "cpu"):
        self.vocab = vocab
        self.device = torch.device(device)
        self._ids: dict[str, list[int]] = {}

    def ids(self, text: str) -> list[int]:
        hit = self._ids.get(text)
        if hit is None:
            hit = self._ids[text] = self.vocab.encode(text)
        return hit

    def __call__(self, model: Seq2SeqAgent, texts: list[str]) -> tuple[Instructions, dict]:
        """Encode the distinct ``texts``; return the encoding and ``text -> row``."""
        rows = {t: i for i, t in enumerate(dict.fromkeys(texts))}
        seqs = [self.ids(t) for t in rows]
        L = max(len(s) for s in seqs)
        tokens = torch.zeros((len(seqs), L), dtype=torch.long)
        for i, s in enumerate(seqs):
            tokens[i, : len(s)] = torch.tensor(s, dtype=torch.long)
        lengths = torch.tensor([len(s) for s in seqs], dtype=torch.long)
        return model.encode(tokens.to(self.device), lengths.to(self.device)), rows

    def take(self, encoded: tuple[Instructions, dict], texts: list[str]) -> Instructions:
        instr, rows = encoded
        index = torch.tensor([rows[t] for t in texts], dtype=torch.long, device=self.device)
        return instr.take(index)


@dataclass
class TeacherResult:
    logits: list
    """Per step, ``B x C_t`` logits with padding and blocked moves at ``-inf``."""
    targets: torch.Tensor
    """``T x B`` teacher actions (0 where ended)."""
    mask: torch.Tensor
    """``T x B`` bool, running episodes."""
    encodings: torch.Tensor
    """``B x H``: the last decoder hidden state of each episode."""


@dataclass
class SampleResult:
    log_probs: torch.Tensor
    entropies: torch.Tensor
    values: torch.Tensor
    rewards: torch.Tensor
    mask: torch.Tensor
    last_value: torch.Tensor
    unfinished: torch.Tensor
    encodings: torch.Tensor
    events: list[CutEvent] = field(default_factory=list)
    """Every blocked choice, with the viewpoints visited before it (``event, path``)."""
    paths: list = field(default_factory=list)


@dataclass
class GreedyResult:
    events: list[CutEvent] = field(default_factory=list)


def _tensors(obs, device):
    feats = torch.from_numpy(obs.features).to(device)
    valid = torch.from_numpy(obs.valid).to(device)
    blocked = torch.from_numpy(obs.blocked).to(device)
    return feats, valid, blocked


def _update(enc, h, active):
    return torch.where(active.unsqueeze(1), h, enc)


def teacher_rollout(model: Seq2SeqAgent, batch: NavBatch, instr: Instructions) -> TeacherResult:
    """Follow each episode's reference path (teacher forcing) to its end, then stop."""
    device = instr.ctx.device
    h, c, prev = model.start(instr)
    enc = torch.zeros_like(h)
    logits_seq, targets, masks = [], [], []
    limit = max(len(e.ref) for e in batch.episodes) + 1
    for _ in range(limit):
        obs = batch.observe()
        if not obs.active.any():
            break
        feats, valid, blocked = _tensors(obs, device)
        teacher = batch.teacher()
        if obs.blocked[np.arange(len(batch)), np.maximum(teacher, 0)].any():
            raise RuntimeError("the teacher chose a deleted edge")
        logits, h, c, _ = model.step(instr, h, c, prev, feats, valid)
        active = torch.from_numpy(obs.active).to(device)
        enc = _update(enc, h, active)
        a = np.where(obs.active, teacher, STOP)
        logits_seq.append(logits.masked_fill(blocked, NEG_INF))
        targets.append(torch.from_numpy(a))
        masks.append(active)
        at = torch.from_numpy(a).to(device)
        prev = model.embed_action(feats[torch.arange(len(batch), device=device), at])
        batch.step(a)
    return TeacherResult(logits_seq, torch.stack(targets).to(device), torch.stack(masks), enc)


def _entropy(logits: torch.Tensor) -> torch.Tensor:
    logp = torch.log_softmax(logits, dim=1)
    p = logp.exp()
    return -(p * logp.masked_fill(p == 0, 0.0)).sum(1)


def sample_rollout(model: Seq2SeqAgent, batch: NavBatch, instr: Instructions,
                   generator: torch.Generator, max_steps: int) -> SampleResult:
    """Sample actions from the agent for up to ``max_steps`` decisions (see the module)."""
    device = instr.ctx.device
    B = len(batch)
    rows = torch.arange(B, device=device)
    h, c, prev = model.start(instr)
    enc = torch.zeros_like(h)
    out = {k: [] for k in ("log_probs", "entropies", "values", "rewards", "mask")}
    events, paths = [], []
    for _ in range(max_steps):
        obs = batch.observe()
        if not obs.active.any():
            break
        feats, valid, blocked = _tensors(obs, device)
        logits, h, c, value = model.step(instr, h, c, prev, feats, valid)
        active = torch.from_numpy(obs.active).to(device)
        enc = _update(enc, h, active)
        probs = torch.softmax(logits.detach(), dim=1).cpu()
        a = torch.multinomial(probs, 1, generator=generator).squeeze(1).numpy().copy()
        cutting = (obs.blocked | obs.trigger)[np.arange(B), a] & obs.active
        masked = logits.masked_fill(blocked, NEG_INF)
        for b in np.flatnonzero(cutting):
            paths.append(batch.path(int(b)))
            events.append(batch.cut(int(b), int(a[b])))
            masked = masked.index_put((torch.tensor([int(b)]), torch.tensor([int(a[b])])),
                                      torch.tensor(NEG_INF, device=device))
            p = torch.softmax(masked[b].detach(), dim=0).cpu()
            a[b] = int(torch.multinomial(p, 1, generator=generator))
        a = np.where(obs.active, a, STOP)
        at = torch.from_numpy(a).to(device)
        logp = torch.log_softmax(masked, dim=1)[rows, at]
        out["log_probs"].append(torch.where(active, logp, torch.zeros_like(logp)))
        ent = _entropy(masked)
        out["entropies"].append(torch.where(active, ent, torch.zeros_like(ent)))
        out["values"].append(value)
        prev = model.embed_action(feats[rows, at])
        out["rewards"].append(torch.from_numpy(batch.step(a)).to(device))
        out["mask"].append(active)
    unfinished = torch.tensor([not e.ended for e in batch.episodes], device=device)
    last_value = torch.zeros(B, device=device)
    if unfinished.any():
        with torch.no_grad():
            obs = batch.observe()
            feats, valid, _ = _tensors(obs, device)
            _, _, _, last_value = model.step(instr, h, c, prev, feats, valid)
    batch.end()
    st = {k: torch.stack(v) if v else torch.zeros((0, B), device=device) for k, v in out.items()}
    return SampleResult(st["log_probs"], st["entropies"], st["values"], st["rewards"],
                        st["mask"].bool(), last_value, unfinished, enc, events, paths)


@torch.no_grad()
def greedy_rollout(model: Seq2SeqAgent, batch: NavBatch, instr: Instructions,
                   max_steps: int) -> GreedyResult:
    """Take the most probable action for up to ``max_steps`` decisions; a blocked choice gives
    the best remaining one."""
    device = instr.ctx.device
    B = len(batch)
    rows = torch.arange(B, device=device)
    h, c, prev = model.start(instr)
    events = []
    for _ in range(max_steps):
        obs = batch.observe()
        if not obs.active.any():
            break
        feats, valid, blocked = _tensors(obs, device)
        logits, h, c, _ = model.step(instr, h, c, prev, feats, valid)
        first = logits.argmax(1).cpu().numpy()
        a = logits.masked_fill(blocked, NEG_INF).argmax(1).cpu().numpy().copy()
        for b in np.flatnonzero(obs.blocked[np.arange(B), first] & obs.active):
            events.append(batch.cut(int(b), int(first[b])))
        a = np.where(obs.active, a, STOP)
        prev = model.embed_action(feats[rows, torch.from_numpy(a).to(device)])
        batch.step(a)
    batch.end()
    return GreedyResult(events)
