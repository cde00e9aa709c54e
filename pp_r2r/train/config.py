"""What a training run depends on: :class:`TrainConfig`, written to the run's ``config.json``.

The knobs of the method are fields here, recorded in ``config.json`` and ``results.json`` and
shown by ``pp-r2r train-report``: the weights of Eq. 8 (``lambda_il``, ``lambda_f``,
``lambda_p``; the paper's 0.2, 1 and 1), the temperature ``tau`` of Eq. 4-5 (the paper gives no
value) and ``contrastive_warmup``, the iterations before ``L_f`` and ``L_p`` start (the paper
does not say; 0: at once).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from pp_r2r.core.perturb import POLICIES
from pp_r2r.train import LAMBDA_F, LAMBDA_IL, LAMBDA_P, TAU, VARIANTS

__all__ = ["TrainConfig", "SAVE_EVERY", "EVAL_PATHS"]

SAVE_EVERY = 100
"""Default iterations between two checkpoints of a run (what ``--resume`` continues from)."""
EVAL_PATHS = 200
"""Default R2R paths per split of the periodic validation (``eval_every``)."""


@dataclass(frozen=True)
class TrainConfig:
    """Everything a run depends on (written to ``config.json``)."""

    variant: str = "proper"
    iters: int = 40
    seed: int = 0
    device: str = "cpu"
    threads: int = 1
    data: str | None = None
    r2r: str | None = None
    connectivity: str | None = None
    features: str | None = None
    init: str | None = None
    """A checkpoint (``.pt`` file, or a run directory: its ``checkpoints/last.pt``) whose weights
    the run starts from (fine-tuning); ``None``: random weights."""
    init_optimizer: bool = False
    """With ``init``: also take the checkpoint's Adam state (its moments), as EnvDrop's
    fine-tuning does; the learning rate stays ``lr``."""
    batch_size: int = 16
    pool_batch_size: int = 8
    max_steps: int = 20
    embed: int = 64
    hidden: int = 128
    dropout: float = 0.1
    lr: float = 1e-3
    grad_clip: float = 5.0
    tau: float = TAU
    lambda_il: float = LAMBDA_IL
    lambda_f: float = LAMBDA_F
    lambda_p: float = LAMBDA_P
    contrastive_warmup: int = 0
    """``proper``: ``L_f`` and ``L_p`` are left out of the first N iterations (which then are
    exactly those of ``progressive`` with the same seed), and start at iteration N + 1."""
    gamma: float = 0.9
    perturb_prob: float = 0.5
    max_intra: int = 4
    min_count: int = 5
    save_every: int = SAVE_EVERY
    """Write ``checkpoints/last.pt`` every N iterations (0: only at the end)."""
    eval_every: int = 0
    """Validate every N iterations (0: never) on ``eval_paths`` paths per split, into the log
    (the figure of SPL against the share of perturbed data)."""
    eval_paths: int = EVAL_PATHS
    eval_batch_size: int = 64
    eval_limit: int | None = None
    """Score only the first N entries of each evaluation split (``None``: all)."""
    gt_policy: str | None = None
    """Ground-truth policy of the Algorithm 2 pool (:data:`pp_r2r.core.perturb.POLICIES`);
    ``None``: the dataset's. :func:`~pp_r2r.train.loop.train` records the one it used."""

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {', '.join(VARIANTS)}, not {self.variant!r}")
        for name in ("batch_size", "max_steps", "embed", "hidden", "threads", "eval_batch_size",
                     "min_count", "eval_paths"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1")
        for name in ("iters", "pool_batch_size", "max_intra", "save_every", "seed",
                     "contrastive_warmup", "eval_every"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must not be negative")
        if self.hidden % 2:
            raise ValueError("hidden must be even (the encoder is bidirectional)")
        if not 0.0 <= self.perturb_prob <= 1.0:
            raise ValueError("perturb_prob must lie in [0, 1]")
        if not self.tau > 0:
            raise ValueError("tau must be positive")
        for name in ("lambda_il", "lambda_f", "lambda_p"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must not be negative")
        if self.gt_policy is not None and self.gt_policy not in POLICIES:
            raise ValueError(f"gt_policy must be one of {', '.join(POLICIES)}, not "
                             f"{self.gt_policy!r}")
        if self.init_optimizer and self.init is None:
            raise ValueError("init_optimizer needs init (a checkpoint to take it from)")

    @property
    def uses_pool(self) -> bool:
        return self.variant != "baseline"

    @property
    def progressive(self) -> bool:
        return self.variant in ("progressive", "proper")

    @property
    def contrastive(self) -> bool:
        return self.variant == "proper"

    def contrastive_at(self, n: int) -> bool:
        """Whether iteration ``n`` (from 1) trains with ``L_f`` and ``L_p``.

        >>> cfg = TrainConfig(contrastive_warmup=2)
        >>> [cfg.contrastive_at(n) for n in (1, 2, 3)]
        [False, False, True]
        """
        return self.contrastive and n > self.contrastive_warmup

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict) -> TrainConfig:
        """The config of a ``to_json`` dict; fields it lacks (an older run) take their
        defaults, unknown ones are an error."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown field(s) {', '.join(unknown)}")
        return cls(**data)

    def differences(self, other: TrainConfig) -> list[str]:
        """The fields whose values differ, as ``name: this -> other``.

        >>> TrainConfig(lr=0.1).differences(TrainConfig(lr=0.2, seed=3))
        ['seed: 0 -> 3', 'lr: 0.1 -> 0.2']
        """
        a, b = self.to_json(), other.to_json()
        return [f"{k}: {a[k]!r} -> {b[k]!r}" for k in a if a[k] != b[k]]
