"""pp-r2r: build, check and use PP-R2R, the path-perturbed Room-to-Room benchmark.

Importing the package imports none of its modules: each public name below is imported on first
use (``pp_r2r.parse_connectivity``, ``from pp_r2r import evaluate``), so that each command
starts fast and so that :mod:`pp_r2r.adapters`, imported by the agent codebases, pulls in only
what it needs (numpy and networkx; none of the command line's packages). On Python 3.6, where a
module has no ``__getattr__``, import the names from their modules
(``from pp_r2r.adapters import EpisodeGraphs``).
"""

from pp_r2r._startup import program_start

program_start()  # the pp-r2r program only: Ctrl-C while importing, garbage collection

from pp_r2r._version import __version__  # noqa: E402

_LAZY = {
    "episode_id": "pp_r2r.core.ids",
    "parse_connectivity": "pp_r2r.core.graph",
    "ConnectivityStore": "pp_r2r.io.connectivity",
    "load_scan_graph": "pp_r2r.io.connectivity",
    "EntryPerturbation": "pp_r2r.core.records",
    "cuts_of": "pp_r2r.core.entry",
    "AnnotationFile": "pp_r2r.io.annotations",
    "parse_annotation_arg": "pp_r2r.io.annotations",
    "read_annotations": "pp_r2r.io.annotations",
    "split_name": "pp_r2r.io.annotations",
    "AnnotationError": "pp_r2r.errors",
    "ConnectivityError": "pp_r2r.errors",
    "InputError": "pp_r2r.errors",
    "OutputError": "pp_r2r.errors",
    "PPR2RError": "pp_r2r.errors",
    "deletable_steps": "pp_r2r.core.nx_functions",
    "is_deletable": "pp_r2r.core.nx_functions",
    "perturbations": "pp_r2r.core.nx_functions",
    "perturbed_gt_path": "pp_r2r.core.nx_functions",
    "POLICIES": "pp_r2r.core.perturb",
    "MultiPerturbation": "pp_r2r.core.records",
    "Perturbation": "pp_r2r.core.records",
    "Perturber": "pp_r2r.core.perturb",
    "deletion_sets": "pp_r2r.core.sets",
    "scan_radius": "pp_r2r.core.radius",
    "BuildResult": "pp_r2r.builder",
    "build_dataset": "pp_r2r.builder",
    "validate_dataset": "pp_r2r.validate",
    "evaluate": "pp_r2r.evaluate",
    "NavEnv": "pp_r2r.core.navigation",
    "dataset_stats": "pp_r2r.stats",
    "download_data": "pp_r2r.download",
}
"""Each public name and the module it is imported from on first use."""


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError("module 'pp_r2r' has no attribute {!r}".format(name))
    import importlib

    return getattr(importlib.import_module(module), name)


__all__ = ["__version__", *sorted(_LAZY)]
