"""The split files and deletable-edge tables of the builds of ``tests/golden.py`` are, byte for
byte, the recorded ones (``tests/data/golden.json``; ``make golden`` records them again when a
change alters them on purpose)."""

from __future__ import annotations

import pytest

from golden import CASES, differences, digests, recorded

pytestmark = pytest.mark.realdata


@pytest.mark.parametrize("name", CASES)
def test_outputs_are_the_recorded_ones(golden_build, name):
    expected = {k: v for k, v in recorded().items() if k.startswith(f"{name}/")}
    assert expected, f"no digest recorded for case {name}"
    assert differences(digests(name, golden_build(name)), expected) == []


def test_every_recorded_output_belongs_to_a_case():
    assert {k.split("/")[0] for k in recorded()} == set(CASES)
