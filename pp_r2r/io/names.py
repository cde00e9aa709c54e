"""Names taken from inputs, checked before they touch the file system.

Datasets, annotation files and mirrors come from other people, and every name they hold is a
path waiting to happen: a scan id is joined into ``{scan}_connectivity.json``, a manifest names
its split files, a mirror answers with file names. One rule holds for all of them, here:

* a **file name** is a plain relative name inside its folder: not empty, no NUL or other
  control character, not absolute, no ``..`` or ``.`` part, no backslash, and no ``/`` unless
  the place allows a sub-folder (a manifest's ``deletable_edges/R2R_train.json``);
* once joined to its folder, the path must not lead out of it through a symbolic link;
* a **name the user gives** for an output (``build --name``) or an input whose name becomes one
  (an annotation file, whose split file keeps its name) must be usable as one file name
  everywhere (:func:`plain_name_problem`): no control character (a newline), no byte that is
  not UTF-8, no ``/`` or ``\\``, not ``.`` or ``..``, at most 255 bytes;
* a **scan id** or **viewpoint id** has the shape of Matterport3D's (``17DRP5sb8fy``,
  ``0b22fa63d0f54a529c525afbf2e8bb25``): letters, digits, ``_`` and ``-``, 1 to 64 of them,
  which is what :data:`ID_PATTERN` accepts and the entry schema says.

Each check raises :class:`UnsafeName`, an :class:`~pp_r2r.errors.InputError` whose one-line
message names the file, the entry and the field it came from (``where``) and says what is
accepted.
"""

import os
import re
from pathlib import Path, PurePosixPath
from typing import Optional

from pp_r2r.errors import InputError
from pp_r2r.io.files import PathLike, show_path

__all__ = ["ID_PATTERN", "ID_SHAPE", "UnsafeName", "name_problem", "check_name", "inside",
           "check_id", "is_id", "id_text", "is_id_shaped", "are_ids_shaped", "printable", "plain_name_problem",
           "check_plain_name", "check_input_file_name"]

ID_PATTERN = r"^[A-Za-z0-9_-]{1,64}(?!\n)$"
"""The shape of a scan or viewpoint id, as ``schemas/entry.schema.json`` gives it (the
``(?!\\n)`` only stops regular expression engines whose ``$`` also matches before a final
newline, as Python's, from accepting one; :func:`is_id_shaped` matches the whole text)."""
ID_SHAPE = "letters, digits, '_' and '-' (1 to 64), as Matterport3D's 17DRP5sb8fy"
_ID = re.compile(r"[A-Za-z0-9_-]{1,64}")
_IDS = re.compile(r"[A-Za-z0-9_-]{1,64}(?: [A-Za-z0-9_-]{1,64})*")
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


class UnsafeName(InputError):
    """A name from an input that would reach outside its folder, or is not a name at all."""


def _show(name: object, limit: int = 80) -> str:
    """``repr(name)``, cut to ``limit`` characters (a text keeps its closing quote).

    >>> _show("x" * 100, 12)
    "'xxxxxxx...'"
    """
    text = repr(name)
    if len(text) <= limit:
        return text
    if isinstance(name, str):
        return text[: limit - 4] + "..." + text[-1]
    return text[: limit - 3] + "..."


def printable(value: object, limit: int = 80) -> str:
    """``value`` as a message shows it: as it is when it is a short text without control
    characters, else quoted (``repr``) and cut to ``limit`` characters, so that an error stays
    one line whatever an input holds.

    >>> print(printable("5593_0"), printable("a" + chr(10) + "b"), printable("x" * 100)[-6:])
    5593_0 'a\\nb' xx...'
    """
    text = str(value)
    if len(text) <= limit and not _CONTROL.search(text):
        return text
    return _show(value, limit)


def is_id(value: object) -> bool:
    """Whether ``value`` can be an entry's id (``path_id``, ``instr_id``, ``inst_idx``, ...):
    an integer that is not a boolean, or a non-empty string. Every reader that looks an entry
    up by its id, or checks that it has one, asks this.

    >>> is_id(3), is_id("p3"), is_id(""), is_id(True), is_id(None), is_id(3.0)
    (True, True, False, False, False, False)
    """
    kind = type(value)
    if kind is int or kind is str:  # the common case first: validate asks per entry
        return value != ""
    return kind is not bool and isinstance(value, (int, str)) and value != ""


def id_text(value: object) -> Optional[str]:
    """``value`` as the text an id is compared by (``5593`` and ``"5593"`` are the same id),
    or ``None`` when :func:`is_id` says it is not one.

    >>> id_text(5593), id_text("5593_0"), id_text(""), id_text(False)
    ('5593', '5593_0', None, None)
    """
    return str(value) if is_id(value) else None


def is_id_shaped(value: object) -> bool:
    """Whether ``value`` has the shape of a scan or viewpoint id (:data:`ID_PATTERN`).

    >>> is_id_shaped("17DRP5sb8fy"), is_id_shaped("../x"), is_id_shaped(3)
    (True, False, False)
    """
    return isinstance(value, str) and _ID.fullmatch(value) is not None


def are_ids_shaped(values: list) -> bool:
    """Whether ``values`` is a non-empty list of strings each of which :func:`is_id_shaped`
    (a path's viewpoints): one match over the strings joined by spaces, where the spaces are
    only the joins (so that ``"b 2"`` is not read as two ids).

    >>> are_ids_shaped(["a1", "b_2"]), are_ids_shaped(["a1", "b 2"]), are_ids_shaped(["a", 3])
    (True, False, False)
    """
    if not (isinstance(values, list) and values and all(isinstance(v, str) for v in values)):
        return False
    joined = " ".join(values)
    return joined.count(" ") == len(values) - 1 and _IDS.fullmatch(joined) is not None


def name_problem(name: object, *, subfolders: bool = False) -> Optional[str]:
    """Why ``name`` is not a plain relative file name, or ``None`` when it is one.

    >>> name_problem("R2R_train.json") is None, name_problem("deletable_edges/a.json") is None
    (True, False)
    >>> name_problem("deletable_edges/a.json", subfolders=True) is None
    True
    >>> name_problem("../x.json"), name_problem("/etc/passwd"), name_problem("a\\x00b")
    ("has a '..' part", 'is an absolute path', 'holds a control character')
    """
    if not isinstance(name, str):
        return f"is a {type(name).__name__}, not a file name"
    if not name:
        return "is empty"
    if _CONTROL.search(name):
        return "holds a control character"
    if "\\" in name:
        return "holds a backslash"
    if name.startswith("/"):
        return "is an absolute path"
    parts = name.split("/")
    if ".." in parts:
        return "has a '..' part"
    if any(p in ("", ".") for p in parts):
        return "has an empty or '.' part"
    if len(parts) > 1 and not subfolders:
        return "holds a '/' (a plain file name is expected)"
    if PurePosixPath(name).is_absolute():  # pragma: no cover - caught above
        return "is an absolute path"
    return None


def check_name(name: object, where: str, *, subfolders: bool = False) -> str:
    """``name`` if it is a plain relative file name (see :func:`name_problem`), else
    :class:`UnsafeName` naming ``where`` (file, entry and field)."""
    why = name_problem(name, subfolders=subfolders)
    if why is not None:
        raise UnsafeName(f"{where}: {_show(name)} {why} - only a plain relative file name "
                         "inside its folder is accepted")
    return name


def inside(folder: PathLike, name: object, where: str, *,
           subfolders: bool = False) -> Path:
    """``folder / name``, checked: ``name`` is a plain relative name and the path, symbolic
    links followed, stays inside ``folder``.

    The path itself need not exist; where it does (or a folder on the way does), links are
    followed to where they lead.
    """
    check_name(name, where, subfolders=subfolders)
    base = Path(folder)
    path = base / name
    real_base = base.resolve()
    real = path.resolve()
    if real != real_base and real_base not in real.parents:
        raise UnsafeName(f"{where}: {_show(name)} leads out of {base} (through a symbolic link "
                         f"to {real}) - only files inside the folder are read")
    return path


def check_id(value: object, where: str, kind: str = "scan id") -> str:
    """``value`` if it has the shape of a Matterport3D id (:data:`ID_PATTERN`), else
    :class:`UnsafeName` naming ``where`` and saying what is accepted.

    >>> check_id("17DRP5sb8fy", "x: field 'scan'")
    '17DRP5sb8fy'
    >>> try:
    ...     check_id("../etc", "R2R_train.json: entry 3: field 'scan'")
    ... except UnsafeName as err:
    ...     print(err)
    R2R_train.json: entry 3: field 'scan': '../etc' is not a scan id - letters, digits, '_' and '-' (1 to 64), as Matterport3D's 17DRP5sb8fy
    """
    if is_id_shaped(value):
        return value
    raise UnsafeName(f"{where}: {_show(value)} is not a {kind} - {ID_SHAPE}")


def plain_name_problem(name: object) -> Optional[str]:
    """Why ``name`` cannot be one file name on every system (and in a manifest, which is UTF-8
    JSON), or ``None`` when it can.

    >>> plain_name_problem("pp_r2r_k2") is None, plain_name_problem("../../x")
    (True, 'holds a path separator')
    >>> plain_name_problem("a\\nb")
    'holds a control character (a newline, a tab, ...)'
    >>> plain_name_problem(".."), plain_name_problem("caf\\udce9")
    ("is '.' or '..'", 'holds a byte that is not UTF-8')
    """
    if not isinstance(name, str):
        return f"is a {type(name).__name__}, not a name"
    if not name:
        return "is empty"
    try:
        size = len(name.encode("utf-8"))
    except UnicodeEncodeError:  # a surrogate: a byte of a file name that is not UTF-8
        return "holds a byte that is not UTF-8"
    if _CONTROL.search(name):
        return "holds a control character (a newline, a tab, ...)"
    if "/" in name or "\\" in name:
        return "holds a path separator"
    if name in (".", ".."):
        return "is '.' or '..'"
    if size > 255:
        return f"is {size} bytes long, more than the 255 a file name may have"
    return None


def check_plain_name(name: object, where: str) -> str:
    """``name`` if :func:`plain_name_problem` finds nothing, else :class:`UnsafeName` naming
    ``where`` (an option: ``--name``)."""
    why = plain_name_problem(name)
    if why is not None:
        raise UnsafeName(f"{where}: {_show(name)} {why} - a name must be usable as a file name")
    return name


def check_input_file_name(path: PathLike) -> Path:
    """``path`` if its last part can be the name of an output file (a build's split file keeps
    its input's name, as ``export --to r2r-enc`` its ``--enc`` file's), else
    :class:`UnsafeName` naming the file, quoted so that the message stays one line."""
    path = Path(path)
    why = plain_name_problem(path.name)
    if why is not None:
        raise UnsafeName(f"{show_path(path)}: its file name {why} - the file written from "
                         "it keeps its name: rename the file")
    return path
