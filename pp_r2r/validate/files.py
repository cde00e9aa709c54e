"""A file the manifest lists, against the manifest: presence, ``num_bytes`` and ``sha256``."""

from __future__ import annotations

from pp_r2r.io.jsonio import file_sha256
from pp_r2r.validate.registry import Subject
from pp_r2r.validate.state import is_number, leads_out

__all__ = ["check_file"]


def check_file(sub: Subject, rel: str, expected: dict | None, where: str | None) -> bool:
    """``missing_file``, ``size``, ``checksum``: ``rel`` (relative to the dataset) is there,
    with the size and SHA-256 of the manifest's ``expected`` record (at ``where`` in the
    manifest); whether it is there."""
    run = sub.run
    run.listed.add(rel)
    path = run.dir / rel
    if not path.is_file():
        listed = f" (manifest.json lists it at {where})" if where else ""
        what = "is not a regular file" if path.exists() else "is not"
        sub.add("missing_file", f"{rel} {what} in the dataset directory{listed}")
        return False
    if leads_out(run.dir, rel):
        sub.add("missing_file", f"{rel} is a symbolic link out of the dataset directory, to "
                f"{leads_out(run.dir, rel)} - it is not read")
        return False
    run.report.files_checked += 1
    if not isinstance(expected, dict):
        return True
    size, sha = file_sha256(path)
    if is_number(expected.get("num_bytes")) and size != expected["num_bytes"]:
        sub.add("size", f"{size} bytes, but manifest.json says {expected['num_bytes']}",
                f"{where}.num_bytes")
    if isinstance(expected.get("sha256"), str) and sha != expected["sha256"]:
        sub.add("checksum", f"SHA-256 is {sha}, but manifest.json says {expected['sha256']}",
                f"{where}.sha256")
    return True
