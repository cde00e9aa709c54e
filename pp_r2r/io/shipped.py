"""The lists the package ships in ``pp_r2r/checksums/``: ``{LIST}.sha256`` (``sha256sum``
output, ``HEX  NAME`` lines) and ``{LIST}.size`` (``BYTES  NAME`` lines), the SHA-256 and size
of each file of a release. ``pp-r2r download`` checks what it fetches against them, ``build``
tells a release's annotation files by them (:mod:`pp_r2r.io.releases`), and the connectivity
reader the released connectivity (:func:`pp_r2r.io.connectivity.released_connectivity`).

Read with :mod:`pkgutil` and written for Python 3.6, as :mod:`pp_r2r.io.connectivity`, which
the agent codebases import, reads them too.
"""

import pkgutil
import re
from typing import Dict

from pp_r2r.io.names import check_name

__all__ = ["parse_checksums", "parse_sizes", "shipped_checksums", "shipped_sizes"]


def _parse_lines(text: str, value: str, what: str, source: str) -> Dict[str, str]:
    out = {}
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        m = re.fullmatch(r"({}) [ *](\S.*)".format(value), line)
        if m is None:
            raise ValueError("{}: line {}: not a '{}  NAME' line: {!r}".format(source, n, what,
                                                                           line))
        out[check_name(m.group(2), "{}: line {}".format(source, n))] = m.group(1)
    return out


def parse_checksums(text: str, source: str = "<checksums>") -> Dict[str, str]:
    """File name -> SHA-256 (lower case) from ``sha256sum`` output (``HEX  NAME`` or
    ``HEX *NAME`` lines).

    Raises
    ------
    ValueError
        A line that is not of that form, naming ``source`` and the line number.
    pp_r2r.io.names.UnsafeName
        A name that is not a plain file name.

    Examples
    --------
    >>> parse_checksums("ab" * 32 + "  scans.txt\\n")
    {'scans.txt': 'abababababababababababababababababababababababababababababababab'}
    """
    sums = _parse_lines(text, "[0-9a-fA-F]{64}", "SHA256", source)
    return {name: sha.lower() for name, sha in sums.items()}


def parse_sizes(text: str, source: str = "<sizes>") -> Dict[str, int]:
    """File name -> size in bytes from ``BYTES  NAME`` lines.

    >>> parse_sizes("39217  17DRP5sb8fy_connectivity.json\\n")
    {'17DRP5sb8fy_connectivity.json': 39217}
    """
    return {name: int(n) for name, n in _parse_lines(text, "[0-9]+", "BYTES", source).items()}


def _shipped(name: str):
    """``(text, source)`` of the shipped list ``name`` (``connectivity.sha256``)."""
    data = pkgutil.get_data("pp_r2r", "checksums/" + name)
    if data is None:  # pragma: no cover - a loader that cannot read package data
        raise FileNotFoundError("pp_r2r/checksums/" + name)
    return data.decode("utf-8"), "pp_r2r/checksums/" + name


def shipped_checksums(listing: str) -> Dict[str, str]:
    """The shipped SHA-256 list ``{listing}.sha256``: name -> hex.

    >>> len(shipped_checksums("connectivity")), sorted(shipped_checksums("R2R"))[0]
    (91, 'R2R_test.json')
    """
    return parse_checksums(*_shipped(listing + ".sha256"))


def shipped_sizes(listing: str) -> Dict[str, int]:
    """The shipped sizes ``{listing}.size``: name -> bytes.

    >>> shipped_sizes("NDH")
    {'val_seen.json': 1222988, 'val_unseen.json': 2582887}
    """
    return parse_sizes(*_shipped(listing + ".size"))
