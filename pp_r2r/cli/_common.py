"""The click group and what every command shares: the progress bar and option callbacks."""

from __future__ import annotations

import sys
from typing import Iterable, TypeVar

import click

from pp_r2r._version import __version__

T = TypeVar("T")


def progress(iterable: Iterable[T], label: str, enabled: bool, unit: str = "it") -> Iterable[T]:
    """A tqdm bar on stderr when ``enabled`` and stderr is a terminal, else the iterable;
    ``unit`` names what is counted."""
    if not (enabled and sys.stderr.isatty()):
        return iterable
    from tqdm import tqdm

    return tqdm(iterable, desc=label, file=sys.stderr, leave=False, unit=unit)


no_verify_option = click.option(
    "--no-verify", "no_verify", is_flag=True,
    help="Read the dataset's files even where they are not the ones its manifest lists (by "
    "default each is checked, size and SHA-256, and refused otherwise; docs/security.md).",
)
"""``--no-verify``, on every command that reads a dataset directory."""


def _radius(ctx, param, value):
    from pp_r2r.core.perturb import parse_radius

    try:
        return parse_radius(value)
    except ValueError as err:
        raise click.BadParameter(str(err)) from None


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


@click.group(cls=LazyGroup)
@click.version_option(__version__, prog_name="pp-r2r")
def cli():
    """Build, check and use PP-R2R, the path-perturbed Room-to-Room benchmark (PROPER)."""
