"""What a build reports: per annotation file (:class:`SplitResult`) and for the whole dataset
(:class:`BuildResult`)."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from pp_r2r.core.entry import INSTRUCTION_FIELDS
from pp_r2r.io.annotations import AnnotationFile
from pp_r2r.io.releases import describe_input
from pp_r2r.io.jsonio import is_gzip, is_jsonl

__all__ = ["SplitResult", "BuildResult"]


@dataclass
class SplitResult:
    """What the build did with one annotation file."""

    source: AnnotationFile
    file: str
    num_input_paths: int
    num_perturbable_paths: int = 0
    num_examples: int = 0
    num_instructions: int = 0
    paths_skipped: Counter = field(default_factory=Counter)
    steps_rejected: Counter = field(default_factory=Counter)
    sets_rejected: Counter = field(default_factory=Counter)
    """``--deletions K``: candidate sets of deletable steps the joint rule rejected, by reason."""

    @property
    def format(self) -> str:
        return "jsonl" if is_jsonl(self.file) else "json"

    @property
    def compression(self) -> str | None:
        return "gzip" if is_gzip(self.file) else None

    def add(self, chunk) -> None:
        """Count a :class:`~pp_r2r.builder.worker.Chunk` of this file's entries in."""
        self.num_examples += chunk.num_episodes
        self.num_perturbable_paths += chunk.num_perturbable_paths
        self.num_instructions += chunk.num_instructions
        self.paths_skipped.update(chunk.paths_skipped)
        self.steps_rejected.update(chunk.steps_rejected)
        self.sets_rejected.update(chunk.sets_rejected)


@dataclass
class BuildResult:
    """The finished dataset directory and its manifest."""

    directory: Path
    manifest: dict
    splits: list[SplitResult]
    asymmetric_pairs: dict[str, int]

    def inputs(self) -> list[tuple[str, str | None]]:
        """``(words, warning)`` for each input file, in the order of :attr:`splits`: which
        known release it is, or that it is none (:func:`pp_r2r.io.releases.describe_input`)."""
        records = self.manifest["inputs"]["annotations"]
        return [describe_input(r["file"], r["sha256"]) for r in records]

    def warnings(self) -> list[str]:
        """What the user should know before using the dataset: an input of a known file's name
        that is not that file, a split whose episodes hold no instruction."""
        out = []
        for s, (_, warning) in zip(self.splits, self.inputs()):
            if warning:
                out.append(f"{s.source.split}: {s.source.path} is {warning}")
            if s.num_examples and not s.num_instructions:
                fields = ", ".join(f"'{f}'" for f in INSTRUCTION_FIELDS)
                out.append(
                    f"{s.source.split}: no entry of {s.source.path} has an instruction field "
                    f"({fields}): its {s.num_examples} episodes cannot be scored by pp-r2r eval "
                    "or trained on - is it an R2R-family annotation file?")
        return out
