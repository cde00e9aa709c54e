"""The known releases of the annotation files ``build`` reads, by SHA-256.

The package ships the SHA-256 of every file of the R2R and NDH releases in
``pp_r2r/checksums/`` (the lists ``pp-r2r download`` checks its downloads against). An input
whose bytes are one of these files is that release's file; any other input (an edited R2R
file, another dataset, the bundled demo sample) is not, and ``build`` says so.

>>> known_release("e12fb134dd14a4617d27cdaab560d9029b4bee5b3c740645de49dfb9e2ff585a")
'R2R/R2R_val_unseen.json'
>>> known_release("0" * 64) is None
True
"""

from __future__ import annotations

from functools import lru_cache

from pp_r2r.io.shipped import shipped_checksums

__all__ = ["RELEASES", "known_release", "release_of_name", "describe_input"]

RELEASES = ("R2R", "NDH")
"""The releases whose files the package knows (``pp_r2r/checksums/{name}.sha256``)."""


@lru_cache(maxsize=None)
def _known() -> dict[str, str]:
    """``{sha256: "RELEASE/file"}`` for every file of :data:`RELEASES`."""
    return {digest: f"{release}/{name}" for release in RELEASES
            for name, digest in shipped_checksums(release).items()}


def known_release(sha256: str) -> str | None:
    """``"R2R/R2R_val_seen.json"`` (the release and its file) for the SHA-256 of a known file,
    else ``None``."""
    return _known().get(sha256.lower())


def release_of_name(file_name: str) -> str | None:
    """The known file of that name (``"R2R/R2R_train.json"``), else ``None``: an input of such
    a name whose bytes are not that file's is an edited copy, or another version.

    >>> release_of_name("R2R_train.json"), release_of_name("rxr_train.jsonl")
    ('R2R/R2R_train.json', None)
    """
    return next((v for v in _known().values() if v.split("/", 1)[1] == file_name), None)


@lru_cache(maxsize=None)
def _demo() -> dict[str, str]:
    """``{sha256: file name}`` of the bundled demo sample's annotation files."""
    from pp_r2r.io.demo import DEMO_DIR
    from pp_r2r.io.jsonio import sha256_bytes

    return {sha256_bytes(p.read_bytes()): p.name for p in sorted((DEMO_DIR / "R2R").glob("*"))
            if p.is_file()}


def describe_input(file_name: str, sha256: str) -> tuple[str, str | None]:
    """``(words, warning)``: what an input file is, in a few words for ``build``'s summary, and
    a warning when it bears the name of a known file but has other bytes (else ``None``).

    >>> describe_input("R2R_val_unseen.json",
    ...     "e12fb134dd14a4617d27cdaab560d9029b4bee5b3c740645de49dfb9e2ff585a")
    ('the R2R release', None)
    >>> describe_input("mine.json", "ab" * 32)
    ('not a known R2R or NDH release', None)
    >>> print(describe_input("R2R_val_unseen.json", "ab" * 32)[1])
    not the R2R release's R2R_val_unseen.json (SHA-256 abababababab..., not e12fb134dd14...): \
an edited copy or another version - the dataset built from it is not the published PP-R2R
    """
    known = known_release(sha256)
    if known is not None:
        return f"the {known.split('/', 1)[0]} release", None
    if sha256 in _demo():
        return "the bundled demo sample", None
    words = f"not a known {' or '.join(RELEASES)} release"
    same_name = release_of_name(file_name)
    if same_name is None:
        return words, None
    expected = next(d for d, v in _known().items() if v == same_name)
    return words, (f"not the {same_name.split('/', 1)[0]} release's {file_name} (SHA-256 "
                   f"{sha256[:12]}..., not {expected[:12]}...): an edited copy or another "
                   "version - the dataset built from it is not the published PP-R2R")
