"""Where a fetched file goes: the folders made for it (removed again if they stay empty) and
the rename into place made durable."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["Folders", "fsync_dir"]


class Folders:
    """Folders made for a file, removed again if they stay empty."""

    def __init__(self) -> None:
        self.made: list[Path] = []

    def make(self, folder: Path) -> None:
        missing = []
        while not folder.exists():
            missing.append(folder)
            folder = folder.parent
        for path in reversed(missing):
            try:
                path.mkdir()
            except FileExistsError:  # made meanwhile by someone else: theirs
                continue
            self.made.append(path)

    def tidy(self) -> None:
        for path in reversed(self.made):
            try:
                path.rmdir()
            except OSError:  # not empty (it holds a file now) or gone
                pass


def fsync_dir(directory: Path) -> None:
    """Make a rename in ``directory`` durable (where the system allows it)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # not possible everywhere (Windows); the rename is still atomic
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
