"""Fetch the Matterport3D connectivity graphs, the R2R splits and CVDN's NDH splits, verified.

Every file is checked against the lists shipped in ``pp_r2r/checksums/`` (the SHA-256 and size
of the known-good files); an answer that is not the file asked for is refused before it is kept
(:mod:`pp_r2r.download.fetch` lists what is refused). A file already present and verified is
skipped; a new one is streamed to a hidden temporary name in its target folder, fsync'd,
hashed, and renamed into place only when its size and SHA-256 are the expected ones, so a file
that fails is never kept, under its final name or any other.

The folder written has the layout that ``pp-r2r build`` reads::

    DIR/connectivity/{scan}_connectivity.json, DIR/connectivity/scans.txt
    DIR/R2R/R2R_{train,val_seen,val_unseen,test}.json
    DIR/NDH/{train,val_seen,val_unseen,test}.json

The NDH train and test splits have no known SHA-256: they are fetched only with
``unverified=True`` (``--unverified``), and reported as unverified, with the SHA-256 received.
"""

from pp_r2r.download import fetch, run, sources, stream
from pp_r2r.download.fetch import *  # noqa: F401,F403 (the names in fetch.__all__)
from pp_r2r.download.stream import DEADLINE, GRACE, MIN_RATE, Pace  # noqa: F401
from pp_r2r.download.run import *  # noqa: F401,F403
from pp_r2r.download.sources import *  # noqa: F401,F403

__all__ = [*sources.__all__, *fetch.__all__, *run.__all__, "Pace", "DEADLINE", "MIN_RATE",
           "GRACE"]
