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
from pathlib import Path
from typing import Iterable

import numpy as np

from pp_r2r.errors import InputError
from pp_r2r.io.files import LIMITS, open_user_file, show_path, text_lines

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


FEATURES_LINE_LIMIT = 8 << 20
"""The longest row of a feature file, in bytes: a ResNet-152 row (36 x 2048 float32 in base64)
is 393,236 bytes, so this leaves room for features 20 times as wide."""


def read_features(path: str | os.PathLike, scans: Iterable[str] | None = None) -> FeatureStore:
    """Read an EnvDrop feature TSV, keeping only the rows of ``scans`` (all if ``None``).

    The file is opened through :func:`pp_r2r.io.files.open_user_file` (a regular file of at most
    ``LIMITS["features"]`` bytes: a named pipe or ``/dev/zero`` is refused, never read) and read
    a row at a time, each at most :data:`FEATURES_LINE_LIMIT` bytes.

    Raises
    ------
    InputError
        A missing file or one that is not a regular file, a row too long or not UTF-8 (a binary
        file), a row without six fields, bad base64, or a feature size that is not a multiple
        of 36 float32; one line naming the file and the line.
    """
    path = Path(path)
    keep = None if scans is None else set(scans)
    out: dict = {}
    with open_user_file(path, "feature file", LIMITS["features"]) as (f, _):
        try:
            for n, line in text_lines(f, path, FEATURES_LINE_LIMIT):
                if line:
                    _read_row(path, n, line.split("\t"), keep, out)
        except OSError as err:
            raise InputError(f"{show_path(path)}: cannot read: {err.strerror or err}") from err
    return FeatureStore(out, str(path))


def _read_row(path: Path, n: int, row: list[str], keep: set | None, out: dict) -> None:
    """Check one row of a feature file and add its panorama to ``out`` (when its scan is kept)."""
    if len(row) != len(FIELDS):
        raise InputError(f"{show_path(path)}: line {n}: {len(row)} fields, expected "
                         f"{len(FIELDS)} ({', '.join(FIELDS)})")
    scan, vp = row[0], row[1]
    if keep is not None and scan not in keep:
        return
    try:
        raw = base64.b64decode(row[5], validate=True)
    except ValueError as err:
        raise InputError(f"{show_path(path)}: line {n}: field 'features' is not base64") from err
    if not raw or len(raw) % (4 * VIEWS):
        raise InputError(f"{show_path(path)}: line {n}: field 'features' holds {len(raw)} "
                         "bytes, not 36 float32 views")
    out[scan, vp] = np.frombuffer(raw, dtype="<f4").reshape(VIEWS, -1)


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
