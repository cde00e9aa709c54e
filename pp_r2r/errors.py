"""Typed exceptions raised by pp_r2r; the CLI maps them to exit codes."""

__all__ = [
    "PPR2RError",
    "InputError",
    "ConnectivityError",
    "AnnotationError",
    "OutputError",
    "DownloadError",
    "ChecksumMismatch",
    "EvalError",
    "ValidationError",
    "TrainError",
    "MissingDependency",
]


class PPR2RError(Exception):
    """Base class of every error pp_r2r raises on purpose (exit status 1 in the CLI)."""


class InputError(PPR2RError):
    """An input file is missing, unreadable or malformed."""


class ConnectivityError(InputError):
    """A Matterport3D connectivity file is missing or malformed."""


class AnnotationError(InputError):
    """An R2R-family annotation entry is malformed or does not fit its scan's graph."""


class OutputError(PPR2RError):
    """The output location cannot be written (exists without --force, not writable, ...)."""


class DownloadError(PPR2RError):
    """A file could not be fetched: an HTTP error status, a moved address, a timeout.

    ``report``, when set, is the :class:`pp_r2r.download.DownloadReport` of the whole run
    (what was fetched, skipped and failed before the error was raised).
    """

    def __init__(self, message: str, report=None):
        super().__init__(message)
        self.report = report


class ChecksumMismatch(PPR2RError):
    """A file's SHA-256 differs from the known-good value (the file is not kept)."""


class EvalError(InputError):
    """Predictions that cannot be scored: a missing, unknown or repeated ``instr_id``, or a
    malformed trajectory (``pp-r2r eval``)."""


class ValidationError(PPR2RError):
    """A built dataset breaks its schemas or invariants (``pp-r2r validate``; see
    :mod:`pp_r2r.validate`, whose report lists every problem)."""


class MissingDependency(PPR2RError):
    """An optional dependency is not installed (figures need matplotlib: ``pip install -e
    '.[viz]'`` in the repository folder)."""


class TrainError(PPR2RError):
    """A training run cannot start or go on: PyTorch missing, CUDA asked for but absent, a run
    directory that exists (without ``--force``) or is not a run (``pp-r2r train``,
    ``pp-r2r train-report``; see :mod:`pp_r2r.train`)."""
