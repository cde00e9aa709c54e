"""A small sequence-to-sequence navigation agent (EnvDrop's shape, without the panorama).

Encoder: word embedding and a bidirectional LSTM over the instruction; its last states,
through a linear layer and ``tanh``, start the decoder. Decoder, at each step ``t``:

1. the candidates (:mod:`pp_r2r.train.env` features, stop included) are projected to the hidden
   size and attended with the previous hidden state ``h_{t-1}``;
2. an LSTM cell takes the previous action's embedding and that attended candidate context, and
   gives ``h_t``;
3. ``h_t`` attends to the instruction; ``h~_t = tanh(W [instruction context; h_t])``;
4. the logit of candidate ``j`` is ``<W_l cand_j, h~_t>``; the critic (A2C) reads ``h~_t``.

The trajectory encoding ``E_T`` of Section C.4 is the decoder hidden state ``h_t`` of the step at
which the episode ends (its stop decision, or the step limit).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn.utils.rnn import pack_padded_sequence, pad_packed_sequence

__all__ = ["AgentConfig", "Instructions", "Seq2SeqAgent"]


@dataclass(frozen=True)
class AgentConfig:
    vocab_size: int
    feature_dim: int
    embed: int = 64
    hidden: int = 128
    dropout: float = 0.1

    def to_json(self) -> dict:
        return asdict(self)


@dataclass
class Instructions:
    """Encoded instructions, one row per sequence that uses them."""

    ctx: torch.Tensor
    """``N x L x H``."""
    mask: torch.Tensor
    """``N x L`` bool, True on real tokens."""
    h0: torch.Tensor
    c0: torch.Tensor

    def take(self, index: torch.Tensor) -> Instructions:
        return Instructions(self.ctx[index], self.mask[index], self.h0[index], self.c0[index])


def _attend(query: torch.Tensor, keys: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Softmax(keys . query) over the valid positions, weighted sum of the keys."""
    scores = torch.bmm(keys, query.unsqueeze(2)).squeeze(2)
    scores = scores.masked_fill(~mask, float("-inf"))
    weights = torch.softmax(scores, dim=1)
    return torch.bmm(weights.unsqueeze(1), keys).squeeze(1)


class Seq2SeqAgent(nn.Module):
    """The agent (see the module docstring)."""

    def __init__(self, config: AgentConfig):
        super().__init__()
        self.config = config
        H = config.hidden
        if H % 2:
            raise ValueError("hidden must be even (a bidirectional encoder)")
        self.embed = nn.Embedding(config.vocab_size, config.embed, padding_idx=0)
        self.encoder = nn.LSTM(config.embed, H // 2, batch_first=True, bidirectional=True)
        self.init_h = nn.Linear(H, H)
        self.init_c = nn.Linear(H, H)
        self.cand_proj = nn.Linear(config.feature_dim, H)
        self.action_proj = nn.Linear(config.feature_dim, H)
        self.start_action = nn.Parameter(torch.zeros(H))
        self.cand_query = nn.Linear(H, H, bias=False)
        self.decoder = nn.LSTMCell(2 * H, H)
        self.instr_query = nn.Linear(H, H, bias=False)
        self.out = nn.Linear(2 * H, H)
        self.logit = nn.Linear(H, H, bias=False)
        self.critic = nn.Sequential(nn.Linear(H, H), nn.ReLU(), nn.Linear(H, 1))
        self.drop = nn.Dropout(config.dropout)

    def encode(self, tokens: torch.Tensor, lengths: torch.Tensor) -> Instructions:
        """Encode ``N x L`` token ids (0-padded) of the given ``lengths``."""
        emb = self.drop(self.embed(tokens))
        packed = pack_padded_sequence(emb, lengths.cpu(), batch_first=True, enforce_sorted=False)
        out, (h, c) = self.encoder(packed)
        ctx, _ = pad_packed_sequence(out, batch_first=True, total_length=tokens.shape[1])
        mask = torch.arange(tokens.shape[1], device=tokens.device)[None, :] < lengths[:, None]
        h = torch.cat([h[0], h[1]], dim=1)
        c = torch.cat([c[0], c[1]], dim=1)
        return Instructions(self.drop(ctx), mask, torch.tanh(self.init_h(h)), self.init_c(c))

    def start(self, instr: Instructions) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(h, c, previous-action embedding)`` before the first step."""
        n = instr.h0.shape[0]
        return instr.h0, instr.c0, self.start_action.expand(n, -1)

    def embed_action(self, features: torch.Tensor) -> torch.Tensor:
        """Embedding of the taken action's candidate features (``B x F``)."""
        return torch.tanh(self.action_proj(features))

    def step(self, instr: Instructions, h: torch.Tensor, c: torch.Tensor,
             prev_action: torch.Tensor, features: torch.Tensor, valid: torch.Tensor):
        """One decoder step.

        Returns
        -------
        logits : ``B x C`` (``-inf`` on padding; blocked moves are the caller's to mask)
        h, c : the new decoder state (``h`` is the trajectory encoding when the episode ends)
        value : ``B`` critic values
        """
        cands = torch.tanh(self.cand_proj(self.drop(features)))
        cand_ctx = _attend(self.cand_query(h), cands, valid)
        h, c = self.decoder(torch.cat([prev_action, cand_ctx], dim=1), (h, c))
        instr_ctx = _attend(self.instr_query(h), instr.ctx, instr.mask)
        h_tilde = self.drop(torch.tanh(self.out(torch.cat([instr_ctx, h], dim=1))))
        logits = torch.bmm(self.logit(cands), h_tilde.unsqueeze(2)).squeeze(2)
        logits = logits.masked_fill(~valid, float("-inf"))
        value = self.critic(h_tilde).squeeze(1)
        return logits, h, c, value
