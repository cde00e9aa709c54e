"""Typed exceptions raised by pp_r2r; the CLI maps them to exit codes."""

__all__ = [
    "PPR2RError",
    "InputError",
    "ConnectivityError",
    "AnnotationError",
    "OutputError",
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
