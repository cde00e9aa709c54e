"""Every output of the cases of ``tests/reference_outputs.py`` is the one commit 0959174 wrote.

The record (``tests/data/reference_outputs.json``) was made by running the same commands with
the code of that commit (``python tests/reference_outputs.py record``); see that module for the
cases and for what changed on purpose since.
"""

from __future__ import annotations

import json

import pytest

from reference_outputs import CASES, RECORD, run_cases

pytestmark = pytest.mark.realdata


@pytest.fixture(scope="module")
def digests(real_data, tmp_path_factory):
    return run_cases(tmp_path_factory.mktemp("reference"))


def test_every_output_is_the_recorded_one(digests):
    recorded = json.loads(RECORD.read_text())["sha256"]
    assert sorted(digests) == sorted(recorded)
    changed = sorted(k for k in recorded if digests[k] != recorded[k])
    assert changed == []


def test_the_cases_cover_every_command():
    assert {c.argv[0] for c in CASES} == {"build", "stats", "validate", "eval", "render"}
