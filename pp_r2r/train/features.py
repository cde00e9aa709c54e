"""Precomputed panorama features in EnvDrop's TSV format (optional; no torch).

A feature file (EnvDrop's ``img_features/ResNet-152-imagenet.tsv``) is tab-separated, without a
header, one row per viewpoint: ``scanId, viewpointId, image_w, image_h, vfov, features``, where
``features`` is base64 of float32 ``36 x D`` (``D = 2048`` for ResNet-152), the 36 discretized
views of the panorama. View ``ix`` looks at heading ``(ix % 12) * 30`` degrees and elevation
``(ix // 12 - 1) * 30`` degrees, in the scan's frame (the simulator's convention).

A candidate's image feature is that of the view of the *current* viewpoint that points at it:
the nearest of the 12 headings and of the 3 elevations to the candidate's absolute heading and
elevation (:func:`view_index`), as EnvDrop picks its candidate views.
"""

from __future__ import annotations

import base64
import csv
import math
import os
import sys
from pathlib import Path
from typing import Iterable

import numpy as np

from pp_r2r.errors import InputError

__all__ = ["FIELDS", "VIEWS", "view_index", "FeatureStore", "read_features", "write_features"]

FIELDS = ("scanId", "viewpointId", "image_w", "image_h", "vfov", "features")
VIEWS = 36
_STEP = math.radians(30)


def view_index(heading: float, elevation: float) -> int:
    """The discretized view (0-35) nearest to an absolute ``heading`` and ``elevation``.

    >>> view_index(0.0, 0.0), view_index(math.radians(44), 0.0), view_index(math.radians(350), -0.6)
    (12, 13, 0)
    """
    h = int(round(heading / _STEP)) % 12
    e = min(2, max(0, int(round(elevation / _STEP)) + 1))
    return e * 12 + h


class FeatureStore:
    """``(scan, viewpoint) -> 36 x D`` float32 array.

    Parameters
    ----------
    features : mapping
        ``{(scan, viewpoint): array of shape (36, D)}``.
    """

    def __init__(self, features: dict, source: str | None = None):
        self._features = features
        self.source = source
        dims = {a.shape[1] for a in features.values()}
        if len(dims) > 1:
            raise InputError(f"{source}: feature rows of different widths {sorted(dims)}")
        self.dim = dims.pop() if dims else 0

    def __len__(self) -> int:
        return len(self._features)

    def __contains__(self, key) -> bool:
        return key in self._features

    def panorama(self, scan: str, viewpoint: str) -> np.ndarray:
        """The ``36 x D`` views of ``viewpoint``."""
        try:
            return self._features[scan, viewpoint]
        except KeyError:
            raise InputError(
                f"{self.source}: no image features for viewpoint {viewpoint} of scan {scan} - "
                "use a feature file that covers every scan of the splits, or train without "
                "--features"
            ) from None

    def view(self, scan: str, viewpoint: str, heading: float, elevation: float) -> np.ndarray:
        """The feature of the view of ``viewpoint`` nearest to the absolute direction."""
        return self.panorama(scan, viewpoint)[view_index(heading, elevation)]


def read_features(path: str | os.PathLike, scans: Iterable[str] | None = None) -> FeatureStore:
    """Read an EnvDrop feature TSV, keeping only the rows of ``scans`` (all if ``None``).

    Raises
    ------
    InputError
        A missing file, a row without six fields, bad base64, or a feature size that is not a
        multiple of 36 float32.
    """
    path = Path(path)
    keep = None if scans is None else set(scans)
    out: dict = {}
    csv.field_size_limit(sys.maxsize)
    try:
        with open(path, newline="") as f:
            for n, row in enumerate(csv.reader(f, delimiter="\t"), 1):
                if len(row) != len(FIELDS):
                    raise InputError(
                        f"{path}: line {n}: {len(row)} fields, expected {len(FIELDS)} "
                        f"({', '.join(FIELDS)})"
                    )
                scan, vp = row[0], row[1]
                if keep is not None and scan not in keep:
                    continue
                try:
                    raw = base64.b64decode(row[5], validate=True)
                except ValueError as err:
                    raise InputError(f"{path}: line {n}: field 'features' is not base64") from err
                if len(raw) % (4 * VIEWS):
                    raise InputError(
                        f"{path}: line {n}: field 'features' holds {len(raw)} bytes, not 36 "
                        "float32 views"
                    )
                out[scan, vp] = np.frombuffer(raw, dtype="<f4").reshape(VIEWS, -1)
    except FileNotFoundError as err:
        raise InputError(f"{path}: feature file not found") from err
    except OSError as err:
        raise InputError(f"{path}: cannot read: {err}") from err
    return FeatureStore(out, str(path))


def write_features(path: str | os.PathLike, features: dict, image_w: int = 640,
                   image_h: int = 480, vfov: int = 60) -> None:
    """Write ``{(scan, viewpoint): 36 x D array}`` as an EnvDrop feature TSV (for tests and
    tools that precompute features)."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f, delimiter="\t", lineterminator="\n")
        for (scan, vp), a in features.items():
            a = np.asarray(a, dtype="<f4")
            if a.ndim != 2 or a.shape[0] != VIEWS:
                raise ValueError(f"features of {scan}/{vp} must be 36 x D, not {a.shape}")
            w.writerow([scan, vp, image_w, image_h, vfov, base64.b64encode(a.tobytes()).decode()])
