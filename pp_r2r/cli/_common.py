"""The click group and what every command shares: the progress bar and option callbacks."""

from __future__ import annotations

import errno
import os
import re
import signal
import sys
from typing import Iterable, TypeVar

import click

from pp_r2r._version import __version__

T = TypeVar("T")


def progress(iterable: Iterable[T], label: str, enabled: bool, unit: str = "it") -> Iterable[T]:
    """A tqdm bar on stderr when ``enabled`` and stderr is a terminal, else the iterable;
    ``unit`` names what is counted. An iterable with ``weight(item)`` (and ``len``, and maybe
    its own ``unit``) advances the bar by each item's weight: the build counts paths, not
    chunks."""
    if not (enabled and sys.stderr.isatty()):
        return iterable
    from tqdm import tqdm

    weight = getattr(iterable, "weight", None)
    unit = getattr(iterable, "unit", unit)
    if weight is None:
        return tqdm(iterable, desc=label, file=sys.stderr, leave=False, unit=unit)
    return _weighted(iterable, weight, tqdm(total=len(iterable), desc=label, file=sys.stderr,
                                            leave=False, unit=unit))


def _weighted(iterable, weight, bar):
    with bar:
        for item in iterable:
            yield item
            bar.update(weight(item))


no_verify_option = click.option(
    "--no-verify", "no_verify", is_flag=True,
    help="Read the dataset's files even where they are not the ones its manifest lists (by "
    "default each is checked, size and SHA-256, and refused otherwise; docs/security.md).",
)
"""``--no-verify``, on every command that reads a dataset directory."""


def _radius(ctx, param, value):
    from pp_r2r.core.radius import parse_radius

    try:
        return parse_radius(value)
    except ValueError as err:
        raise click.BadParameter(str(err)) from None


def workers_option(help: str):
    """``--workers N|auto`` (default ``auto``) with the command's ``help``."""
    return click.option("--workers", metavar="N|auto", default="auto", show_default=True,
                        callback=_workers, help=help)


def _workers(ctx, param, value):
    """``--workers N|auto``: ``auto`` or a whole number of at least 1."""
    if value == "auto":
        return value
    try:
        n = int(value)
    except ValueError:
        n = 0
    if n < 1:
        raise click.BadParameter(f"{value!r} is not auto or a whole number of at least 1")
    return n


def _plain_name(ctx, param, value):
    """An option whose value names a file or folder (``build --name``): refused, as a usage
    error (exit status 2), unless it can be one file name everywhere
    (:func:`pp_r2r.io.names.plain_name_problem`)."""
    from pp_r2r.io.names import plain_name_problem

    why = None if value is None else plain_name_problem(value)
    if why is None and value is not None and not re.fullmatch(r"[A-Za-z0-9_.-]+", value):
        why = "holds another character"
    if why is not None:
        from pp_r2r.io.files import show_path

        raise click.BadParameter(f"{show_path(value)} {why} - a name must be usable as a file "
                                 "name: letters, digits, '_', '-' and '.' only")
    return value


def _recorded_path(ctx, param, value):
    """A path the output records (``build --connectivity``, written to the manifest, which is
    UTF-8 JSON): refused, as a usage error, when it holds a byte that is not UTF-8 or a control
    character."""
    if value is None:
        return value
    from pp_r2r.io.files import show_path

    text = os.fsdecode(value)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise click.BadParameter(f"{show_path(text)} holds a byte that is not UTF-8 - the "
                                 "dataset's manifest records it: rename the folder") from None
    if re.search(r"[\x00-\x1f\x7f]", text):
        raise click.BadParameter(f"{show_path(text)} holds a control character - the "
                                 "dataset's manifest records it: rename the folder")
    return value


def _semver(ctx, param, value):
    from pp_r2r.core.ids import check_version

    try:
        return check_version(value)
    except ValueError as err:
        raise click.BadParameter(str(err)) from None


class LazyGroup(click.Group):
    """A group whose commands are imported when first used: ``pp-r2r build`` loads the build's
    command module only, not numpy and networkx with the evaluator's (a third of a second of
    start-up). ``pp-r2r --help`` lists them all, and so imports them all."""

    MODULES = {"build": "build", "download": "download", "eval": "evaluate", "export": "export",
               "render": "render", "stats": "stats", "train": "train", "train-report": "train",
               "validate": "validate"}
    """Each command's module in :mod:`pp_r2r.cli`, which registers it with ``@cli.command``."""

    def list_commands(self, ctx) -> list[str]:
        return sorted(self.MODULES.keys() | self.commands.keys())

    def get_command(self, ctx, name: str):
        if name not in self.commands and name in self.MODULES:
            import importlib

            importlib.import_module(f"pp_r2r.cli.{self.MODULES[name]}")
        return super().get_command(ctx, name)




def force_option(what: str):
    """The ``--force`` option of a command whose outputs are ``what``."""
    return click.option("--force", is_flag=True, help=f"Replace {what} if it exists.")


def refuse_existing(force: bool, *paths) -> None:
    """The one rule for outputs: a file or folder that exists is replaced only with
    ``--force`` (``build``, ``train``, ``export``, ``stats``, ``eval``, ``render`` alike).

    Raises :class:`click.ClickException` (exit status 1) naming the first that exists.
    """
    if force:
        return
    for path in paths:
        if path is not None and os.path.lexists(path):
            raise click.ClickException(f"{path} already exists - pass --force to replace it")


def use_colour(stream=None) -> bool:
    """Whether to colour what goes to ``stream`` (stderr): only on a terminal, and never when
    the environment sets ``NO_COLOR`` (https://no-color.org)."""
    stream = sys.stderr if stream is None else stream
    return not os.environ.get("NO_COLOR") and hasattr(stream, "isatty") and stream.isatty()


def _label(word: str, colour: str) -> str:
    return click.style(word, fg=colour, bold=True) if use_colour() else word


def warn(message: str) -> None:
    """``Warning: MESSAGE`` on stderr, the label in yellow on a terminal."""
    click.echo(f"{_label('Warning:', 'yellow')} {message}", err=True, color=use_colour())


def os_error_line(err: OSError) -> str:
    """One line for an OS error no command turned into its own (a disk that filled up while a
    file was written, a file-size limit, a folder that is not writable): the path and the
    system's reason, never a traceback.

    >>> import errno
    >>> os_error_line(OSError(errno.ENOSPC, "No space left on device", "out/x.json"))
    'cannot write out/x.json: No space left on device'
    """
    from pp_r2r.io.files import show_path

    what = "cannot write" if err.errno in _WRITE_ERRNOS else "cannot use"
    where = show_path(err.filename) if err.filename is not None else "an output"
    return f"{what} {where}: {err.strerror or err}"


_WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EFBIG, errno.EACCES, errno.EROFS, errno.EDQUOT})

INTERRUPTED = "Interrupted (Ctrl-C)."
"""The one line every command prints when Ctrl-C stops it (exit status 130)."""


class Group(LazyGroup):
    """The command group, run as a program: ``Error:`` in red on a terminal, and Ctrl-C one
    line and exit status 130 (not click's ``Aborted!`` and status 1)."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True,
             **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        try:
            try:  # Ctrl-C while the program was imported: see pp_r2r._startup
                signal.signal(signal.SIGINT, signal.default_int_handler)
            except ValueError:  # not the main thread
                pass
            code = super().main(args, prog_name, complete_var, False, **extra)
        except click.UsageError as err:
            err.show()
            sys.exit(err.exit_code)
        except click.ClickException as err:
            click.echo(f"{_label('Error:', 'red')} {err.format_message()}", err=True,
                       color=use_colour())
            sys.exit(err.exit_code)
        except (click.Abort, KeyboardInterrupt):
            click.echo(INTERRUPTED, err=True)
            sys.exit(130)
        except OSError as err:  # writing an output: no space, a size limit, no permission
            click.echo(f"{_label('Error:', 'red')} {os_error_line(err)}", err=True,
                       color=use_colour())
            sys.exit(1)
        sys.exit(code if isinstance(code, int) else 0)

    def format_commands(self, ctx, formatter) -> None:
        """The commands with the first sentence of each description whole (click cuts it
        at the terminal's width, mid-sentence)."""
        rows = [(name, cmd.get_short_help_str(limit=300)) for name, cmd in
                ((n, self.get_command(ctx, n)) for n in self.list_commands(ctx))
                if cmd is not None and not cmd.hidden]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


@click.group(cls=Group)
@click.version_option(__version__, prog_name="pp-r2r")
def cli():
    """Build, check and use PP-R2R, the path-perturbed Room-to-Room benchmark (PROPER)."""
