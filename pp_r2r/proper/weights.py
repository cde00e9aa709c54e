"""The weights of Eq. 8 and the temperature of Eq. 4-5 (no torch, no numpy; Python 3.6+).

Apart from :mod:`pp_r2r.proper.losses` so that a run's configuration can name the defaults
without importing torch.
"""

from typing import NamedTuple

__all__ = ["TAU", "ProperWeights"]

TAU = 0.1
"""Temperature of Eq. 4-5 (the paper does not give its value)."""


class ProperWeights(NamedTuple):
    """``lambda_1``, ``lambda_2``, ``lambda_3`` of Eq. 8 (Section D.1 of the paper): the weights
    of ``L_IL``, ``L_f`` and ``L_p`` beside ``L_RL``.

    >>> ProperWeights()
    ProperWeights(il=0.2, free=1.0, perturbed=1.0)
    """

    il: float = 0.2
    free: float = 1.0
    perturbed: float = 1.0
