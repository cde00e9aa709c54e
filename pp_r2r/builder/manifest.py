"""The ``manifest.json`` of a dataset directory: configuration, provenance and counts.

The manifest is written last, with sorted keys and no wall-clock time (unless
``SOURCE_DATE_EPOCH`` is set), so that the same inputs and options give the same bytes. A
directory without one is not a finished dataset.
"""

from __future__ import annotations

import datetime as _dt
import os
import sys
from typing import TYPE_CHECKING

import orjson

from pp_r2r._version import __version__
from pp_r2r.io.dataset import table_file
from pp_r2r.io.jsonio import dumps_meta, sha256_bytes
from pp_r2r.io.releases import known_release

if TYPE_CHECKING:  # pragma: no cover
    from pp_r2r.builder.results import SplitResult
    from pp_r2r.io.annotations import AnnotationReader
    from pp_r2r.io.connectivity import ScanFile

__all__ = ["SCHEMA_VERSION", "MANIFEST_SCHEMA_ID", "ENTRY_SCHEMA_ID", "build_manifest", "generator"]

SCHEMA_VERSION = "1.0.0"
"""Version of the entry and manifest schemas in ``schemas/`` this build writes."""
MANIFEST_SCHEMA_ID = "https://pp-r2r.github.io/schemas/1.0.0/manifest.schema.json"
ENTRY_SCHEMA_ID = "https://pp-r2r.github.io/schemas/1.0.0/entry.schema.json"


def _created() -> str | None:
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if not epoch:
        return None
    stamp = _dt.datetime.fromtimestamp(int(epoch), tz=_dt.timezone.utc)
    return stamp.strftime("%Y-%m-%dT%H:%M:%SZ")


def generator() -> dict[str, str]:
    """The versions of what made the bytes: pp_r2r, the Python that ran it (``math.fsum``,
    ``math.sqrt``, float formatting) and orjson (parsing and serialisation)."""
    return {"pp_r2r": __version__, "python": "%d.%d.%d" % sys.version_info[:3],
            "orjson": orjson.__version__}


def _split(s: SplitResult, files: dict[str, tuple[int, str]], deletions: int) -> dict:
    opa = table_file(s.file)
    return {
        "name": s.source.split,
        "file": s.file,
        "format": s.format,
        "compression": s.compression,
        "num_bytes": files[s.file][0],
        "sha256": files[s.file][1],
        "num_examples": s.num_examples,
        "num_instructions": s.num_instructions,
        "num_input_paths": s.num_input_paths,
        "num_perturbable_paths": s.num_perturbable_paths,
        "paths_skipped": dict(sorted(s.paths_skipped.items())),
        "steps_rejected": dict(sorted(s.steps_rejected.items())),
        **({"sets_rejected": dict(sorted(s.sets_rejected.items()))} if deletions > 1 else {}),
        "deletable_edges": {"file": opa, "num_bytes": files[opa][0], "sha256": files[opa][1]},
    }


def build_manifest(
    *,
    name: str,
    version: str,
    config: dict,
    annotations: list[AnnotationReader],
    connectivity: list[ScanFile],
    radius_per_scan: dict[str, float | None] | None,
    splits: list[SplitResult],
    files: dict[str, tuple[int, str]],
    asymmetric_pairs: dict[str, int],
    connectivity_folder: str | None = None,
) -> dict:
    """Assemble the manifest; ``files`` maps each written file to ``(num_bytes, sha256)``.

    ``inputs.annotations[].release`` names the known release an input is
    (:func:`pp_r2r.io.releases.known_release`, ``null`` for any other file);
    ``inputs.connectivity_folder`` is the folder the graphs were read from (absolute), where
    the commands that read the dataset look for them (:meth:`pp_r2r.io.dataset.Dataset.connectivity`).
    """
    manifest = {
        "name": name,
        "version": version,
        "schema_version": SCHEMA_VERSION,
        "schema": MANIFEST_SCHEMA_ID,
        "entry_schema": ENTRY_SCHEMA_ID,
        "generator": generator(),
        "config": config,
        "config_sha256": sha256_bytes(dumps_meta(config)),
        "inputs": {
            "annotations": [
                {"split": a.source.split, "file": a.source.path.name, "num_bytes": a.num_bytes,
                 "sha256": a.sha256, "release": known_release(a.sha256)}
                for a in annotations
            ],
            **({} if connectivity_folder is None else
               {"connectivity_folder": connectivity_folder}),
            "connectivity": [
                {"scan": f.scan, "file": f.file, "num_bytes": f.num_bytes, "sha256": f.sha256}
                for f in connectivity
            ],
        },
        "radius_per_scan": radius_per_scan,
        "splits": [_split(s, files, config.get("deletions", 1)) for s in splits],
        "warnings": {"asymmetric_pairs": asymmetric_pairs},
    }
    created = _created()
    if created:
        manifest["created"] = created
    return manifest
