"""The agent's own losses: ``L_IL`` (Eq. 6) and ``L_RL`` (Eq. 7, EnvDrop's A2C).

``L_f``, ``L_p`` and Eq. 8 are PROPER's, model-agnostic: :mod:`pp_r2r.proper.losses`.

Pinned choices
--------------
* ``L_IL`` and ``L_RL`` are sums over the steps of the batch divided by the number of steps
  (EnvDrop's ``normalize_loss="total"``).
* ``L_RL`` is EnvDrop's A2C: discounted returns (``gamma = 0.9``) bootstrapped by the critic
  where the step limit cut an episode, advantage ``A_t = R_t - V_t`` (no gradient), plus the
  critic's ``0.5 (R_t - V_t)^2`` and an entropy bonus ``0.01 H_t``.
"""

from __future__ import annotations

from typing import Sequence

import torch

__all__ = ["il_loss", "a2c_loss"]


def il_loss(logits: Sequence[torch.Tensor], targets: torch.Tensor, mask: torch.Tensor
            ) -> torch.Tensor:
    """``L_IL`` of Eq. 6: ``sum_t -log p_t(a*_t)`` over the valid steps, over their number.

    Parameters
    ----------
    logits : sequence of ``B x C_t``
        Per step (the candidate count may change between steps); masked moves ``-inf``.
    targets : ``T x B`` int
        The teacher's actions ``a*_t``.
    mask : ``T x B`` bool
        Steps at which the episode was running.

    >>> lg = [torch.tensor([[0.0, 0.0]]), torch.tensor([[0.0, float("-inf"), 0.0]])]
    >>> t, m = torch.tensor([[1], [2]]), torch.tensor([[True], [True]])
    >>> round(il_loss(lg, t, m).item(), 6)  # (log 2 + log 2) / 2
    0.693147
    """
    total = logits[0].new_zeros(())
    for t, lg in enumerate(logits):
        m = mask[t]
        if m.any():
            logp = torch.log_softmax(lg[m], dim=1)
            total = total - logp.gather(1, targets[t][m].unsqueeze(1)).sum()
    return total / mask.sum().clamp(min=1)


def a2c_loss(log_probs: torch.Tensor, entropies: torch.Tensor, values: torch.Tensor,
             rewards: torch.Tensor, mask: torch.Tensor, last_value: torch.Tensor,
             unfinished: torch.Tensor, gamma: float = 0.9, entropy_weight: float = 0.01
             ) -> dict[str, torch.Tensor]:
    """``L_RL`` of Eq. 7 (A2C): ``sum_t -log p_t(a_t) A_t`` plus critic and entropy terms.

    Parameters
    ----------
    log_probs, entropies, values, rewards : ``T x B``
        Of the actions taken (after any masking), per step.
    mask : ``T x B`` bool
        Steps at which the episode was running.
    last_value : ``B``
        Critic value after the last step (bootstraps the episodes the limit cut).
    unfinished : ``B`` bool
        Episodes that had not stopped when the rollout ended.

    Returns
    -------
    dict with ``loss`` (policy + critic - entropy, over the number of steps), ``policy``,
    ``critic``, ``entropy``.
    """
    m = mask.to(values.dtype)
    ret = last_value.detach() * unfinished.to(values.dtype)
    policy = critic = ent = values.new_zeros(())
    for t in range(values.shape[0] - 1, -1, -1):
        ret = ret * gamma + rewards[t]
        adv = (ret - values[t]).detach()
        policy = policy - (log_probs[t] * adv * m[t]).sum()
        critic = critic + 0.5 * (((ret - values[t]) ** 2) * m[t]).sum()
        ent = ent + (entropies[t] * m[t]).sum()
    n = m.sum().clamp(min=1)
    policy, critic, ent = policy / n, critic / n, ent / n
    return {"loss": policy + critic - entropy_weight * ent, "policy": policy,
            "critic": critic, "entropy": ent}
