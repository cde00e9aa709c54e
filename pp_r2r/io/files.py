"""The one way to open a file the user names: regular files only, bounded, one-line errors.

Every command that reads a file named on its command line (annotations, connectivity files,
predictions, feature files, checkpoints, id lists, configs) opens it here, so that one set of
rules holds for all of them:

* only a **regular file** is opened: the path is looked at with ``os.stat`` first, and a
  folder, a named pipe, a socket or a device (``/dev/zero``) is refused by name without being
  opened for reading. The open itself is non-blocking and what was opened is looked at again
  (``fstat``), so a pipe swapped in between does not make the command wait;
* a **size bound** fitting what the file is (``limit``, in bytes; see :data:`LIMITS`): a file
  larger than that is refused from its size, before it is read, and a file that grows while it
  is read stops at the bound;
* text is read **line by line with a bound** on each line (:func:`text_lines`), so a file
  without newlines is never held whole; a byte that is not UTF-8 is one line naming the file and
  the line.

Every failure is an :class:`~pp_r2r.errors.InputError` whose message is one line naming the file.

Temporary outputs (a download's ``.part`` file, a build's ``.incomplete`` folder) carry their
writer's process id in their name; :func:`remove_dead_leftovers` removes those whose writer is
gone, so that a run killed with SIGKILL leaves nothing for good.
"""

import contextlib
import os
import stat
from typing import BinaryIO, Iterator, List, Optional, Tuple, Union

from pp_r2r.errors import InputError

PathLike = Union[str, "os.PathLike"]
"""A path as the functions here take it: ``str`` or :class:`os.PathLike`."""

__all__ = ["MiB", "GiB", "LIMITS", "file_kind", "check_regular", "open_user_file",
           "read_user_bytes", "text_lines", "show_path", "pid_alive", "leftover_pid",
           "remove_dead_leftovers", "gunzip_bounded", "read_user_content",
           "writer_tag"]

MiB = 1 << 20
GiB = 1 << 30

LIMITS = {
    "annotations": 1 * GiB,
    "connectivity": 64 * MiB,
    "predictions": 1 * GiB,
    "config": 16 * MiB,
    "ids": 256 * MiB,
    "features": 32 * GiB,
    "checkpoint": 4 * GiB,
    "log": 1 * GiB,
}
"""The size bound of each kind of user file, in bytes. R2R's largest annotation file is 18 MB,
a connectivity file at most 1 MB, EnvDrop's ResNet-152 feature file 4.3 GB (10,567 viewpoints),
a checkpoint of the agent of :mod:`pp_r2r.train` tens of MB, its ``log.jsonl`` a few hundred
bytes an iteration: each bound leaves room many times
over and still stops a file that is not what it claims to be before it fills memory."""

LINE_LIMIT = 1 * MiB
"""The longest line of a text file (:func:`text_lines`) unless the caller gives its own: an
EnvDrop feature row is 393,236 bytes (36 x 2048 float32 in base64), a JSON Lines entry a few KB."""

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe"),
          (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a device"), (stat.S_ISBLK, "a device"))


def show_path(path: Union[PathLike, bytes]) -> str:
    """``path`` as a message shows it: quoted (``repr``) when it holds a control character or
    a byte that is not UTF-8, so that the error stays one line.

    >>> show_path("a/b.json"), show_path("a\\nb.json")
    ('a/b.json', "'a\\\\nb.json'")
    """
    text = os.fsdecode(path)
    if any(ord(c) < 32 or ord(c) == 127 or 0xDC80 <= ord(c) <= 0xDCFF for c in text):
        return repr(text)
    return text


def file_kind(mode: int) -> Optional[str]:
    """What a ``st_mode`` is when it is not a regular file (``"a named pipe"``), else ``None``.

    >>> file_kind(stat.S_IFREG), file_kind(stat.S_IFIFO), file_kind(stat.S_IFCHR)
    (None, 'a named pipe', 'a device')
    """
    if stat.S_ISREG(mode):
        return None
    return next((k for test, k in _KINDS if test(mode)), "not a file")


def _refuse_size(path, size: int, limit: Optional[int], what: str) -> None:
    if limit is not None and size > limit:
        raise InputError(f"{show_path(path)}: {size} bytes, more than the {limit} bytes a "
                         f"{what} may have - is it the right file?")


def check_regular(path: PathLike, what: str = "file", limit: Optional[int] = None,
                  hint: str = "") -> os.stat_result:
    """The ``os.stat`` of ``path`` once it is known to be a regular file of at most ``limit``
    bytes; nothing is opened. Raises :class:`InputError` naming the file (``what`` says what it
    should have been: ``"feature file"``; ``hint`` what to do)."""
    try:
        st = os.stat(path)
    except FileNotFoundError as err:
        raise InputError(f"{show_path(path)}: {what} not found{hint}") from err
    except (OSError, ValueError) as err:
        raise InputError(f"{show_path(path)}: cannot read: {_reason(err)}") from err
    _refuse_kind(path, st.st_mode, what, hint)
    _refuse_size(path, st.st_size, limit, what)
    return st


def _refuse_kind(path, mode: int, what: str, hint: str) -> None:
    kind = file_kind(mode)
    if kind is not None:
        must = "" if what == "file" else " - the %s must be one" % what
        raise InputError(f"{show_path(path)}: not a regular file ({kind}){must}{hint}")


def _reason(err: BaseException) -> str:
    return getattr(err, "strerror", None) or str(err) or type(err).__name__


@contextlib.contextmanager
def open_user_file(path: PathLike, what: str = "file", limit: Optional[int] = None,
                   hint: str = "") -> Iterator[Tuple[BinaryIO, int]]:
    """``(binary file, size)``: ``path`` opened for reading once :func:`check_regular` passed,
    without blocking, and checked again on what was opened (a file swapped in between)."""
    check_regular(path, what, limit, hint)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except OSError as err:
        raise InputError(f"{show_path(path)}: cannot read: {_reason(err)}") from err
    try:
        st = os.fstat(fd)
        _refuse_kind(path, st.st_mode, what, hint)
        _refuse_size(path, st.st_size, limit, what)
        f = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with f:
        yield f, st.st_size


def read_user_bytes(path: PathLike, what: str = "file",
                    limit: Optional[int] = None, hint: str = "") -> bytes:
    """The bytes of a user file (see :func:`open_user_file`), at most ``limit`` of them: a file
    that grows past the bound while it is read is refused too."""
    with open_user_file(path, what, limit, hint) as (f, _):
        try:
            data = f.read() if limit is None else f.read(limit + 1)
        except OSError as err:
            raise InputError(f"{show_path(path)}: cannot read: {_reason(err)}") from err
    if limit is not None:
        _refuse_size(path, len(data), limit, what)
    return data


def text_lines(f: BinaryIO, path: PathLike,
               line_limit: int = LINE_LIMIT) -> Iterator[Tuple[int, str]]:
    """``(line number, text)`` of each line of ``f`` (newline removed), decoded as UTF-8.

    A line longer than ``line_limit`` bytes, or one that is not UTF-8 (a binary file), is an
    :class:`InputError` naming ``path`` and the line; no line is read whole past the bound.
    """
    for n, raw in enumerate(iter(lambda: f.readline(line_limit + 1), b""), 1):
        if len(raw) > line_limit and not raw.endswith(b"\n"):
            raise InputError(f"{show_path(path)}: line {n}: longer than {line_limit} bytes - "
                             "is it the right file?")
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as err:
            raise InputError(f"{show_path(path)}: line {n}: not UTF-8 text (byte "
                             f"{err.start + 1} of the line) - is it a binary file?") from None
        yield n, text.rstrip("\r\n")



def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` is running (``os.kill(pid, 0)``; one of another user is)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return pid > 0
    return True


def writer_tag() -> str:
    """``pidPID``, this process's id as temporary names carry it (``.NAME.pidPID.XXXX.part``)."""
    return "pid%d" % os.getpid()


def leftover_pid(name: str, suffix: str) -> Optional[int]:
    """The writer's process id in a temporary name ``.NAME.pidPID.XXXX{suffix}``, else ``None``.

    Temporary files and folders are named so (``tempfile`` with :func:`writer_tag` in the
    prefix): the tag is the next-to-last dotted part, whatever dots ``NAME`` holds, and its
    ``pid`` marks it as one (a name part that is only digits is not taken for a process id).

    >>> leftover_pid(".R2R_train.json.pid4242.k3j_x.part", ".part")
    4242
    >>> leftover_pid(".R2R_train.json.k3j_x.part", ".part"), leftover_pid(".v.7.abc.part", ".part")
    (None, None)
    """
    if not (name.startswith(".") and name.endswith(suffix)):
        return None
    parts = name[1 : len(name) - len(suffix)].split(".")
    tag = parts[-2] if len(parts) >= 3 else ""
    if not (tag.startswith("pid") and tag[3:].isdigit() and len(tag) <= 13):
        return None
    return int(tag[3:])


def remove_dead_leftovers(folder: PathLike, suffix: str) -> List[str]:
    """Remove from ``folder`` the temporary files and folders (``.NAME.pidPID.XXXX{suffix}``) whose
    writer is no longer running: what a killed run left. Those of a live writer (this process
    included) and names without a pid are kept. The paths removed, sorted."""
    import shutil

    removed = []
    try:
        entries = sorted(os.scandir(folder), key=lambda e: e.name)
    except OSError:
        return removed
    for entry in entries:
        pid = leftover_pid(entry.name, suffix)
        if pid is None or pid == os.getpid() or pid_alive(pid):
            continue
        with contextlib.suppress(OSError):
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(entry.path)
            else:
                os.unlink(entry.path)
            removed.append(entry.path)
    return removed


def gunzip_bounded(raw: bytes, path: PathLike, limit: int, what: str = "file") -> bytes:
    """The content of the gzip bytes ``raw`` (of ``path``), refused with one line once it would
    pass ``limit`` bytes: a small file that inflates to gigabytes is stopped at the bound, never
    held whole."""
    import zlib

    out, size, data = [], 0, raw
    try:
        while data:  # one gzip member after another, as gzip.decompress reads them
            d = zlib.decompressobj(wbits=31)
            while data and not d.eof:
                block = d.decompress(data, 1 << 20)
                size += len(block)
                if size > limit:
                    raise InputError(f"{show_path(path)}: inflates to more than the {limit} "
                                     f"bytes a {what} may hold - is it the right file?")
                out.append(block)
                data = d.unconsumed_tail
            if not d.eof:
                raise InputError(f"{show_path(path)}: cannot read: the gzip stream is cut short")
            data = d.unused_data
    except zlib.error as err:
        raise InputError(f"{show_path(path)}: cannot read: not valid gzip ({err})") from None
    return b"".join(out)


def read_user_content(path: PathLike, what: str = "file", limit: Optional[int] = None) -> bytes:
    """The content of a user file: its bytes (:func:`read_user_bytes`), inflated within
    ``limit`` when its name ends in ``.gz`` (:func:`gunzip_bounded`)."""
    raw = read_user_bytes(path, what, limit)
    if not os.fspath(path).endswith(".gz"):
        return raw
    return gunzip_bounded(raw, path, GiB if limit is None else limit, what)
