"""pp-r2r: build, check and use PP-R2R, the path-perturbed Room-to-Room benchmark."""

from pp_r2r._startup import program_start

program_start()  # the pp-r2r program only: Ctrl-C while importing, garbage collection

from pp_r2r._version import __version__
from pp_r2r.core.ids import episode_id
from pp_r2r.core.graph import parse_connectivity
from pp_r2r.io.connectivity import ConnectivityStore, load_scan_graph
from pp_r2r.core.entry import Cuts, cuts_of
from pp_r2r.io.annotations import AnnotationFile, parse_annotation_arg, read_annotations, split_name
from pp_r2r.errors import (
    AnnotationError,
    ConnectivityError,
    InputError,
    OutputError,
    PPR2RError,
)
from pp_r2r.core.nx_functions import deletable_steps, is_deletable, perturbations, perturbed_gt_path
from pp_r2r.core.perturb import (
    POLICIES,
    MultiPerturbation,
    Perturbation,
    Perturber,
    deletion_sets,
    scan_radius,
)

# The commands' entry points, imported on first use so that each command starts fast.
_LAZY = {
    "BuildResult": "pp_r2r.builder",
    "build_dataset": "pp_r2r.builder",
    "validate_dataset": "pp_r2r.validate",
    "evaluate": "pp_r2r.evaluate",
    "NavEnv": "pp_r2r.core.navigation",
    "dataset_stats": "pp_r2r.stats",
    "download_data": "pp_r2r.download",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'pp_r2r' has no attribute {name!r}")


__all__ = [
    "__version__",
    "AnnotationError",
    "AnnotationFile",
    "ConnectivityError",
    "ConnectivityStore",
    "Cuts",
    "InputError",
    "MultiPerturbation",
    "OutputError",
    "POLICIES",
    "PPR2RError",
    "Perturbation",
    "Perturber",
    "cuts_of",
    "deletable_steps",
    "deletion_sets",
    "episode_id",
    "is_deletable",
    "load_scan_graph",
    "parse_annotation_arg",
    "parse_connectivity",
    "perturbations",
    "perturbed_gt_path",
    "read_annotations",
    "scan_radius",
    "split_name",
    *_LAZY,
]
