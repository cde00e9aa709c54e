"""``validate`` with several processes (:mod:`pp_r2r.validate.parallel`): the entries of a split
shared out by scan, the report the same as one process's, problem for problem and in order,
also where a problem can only be seen across the processes (an id of another scan's entry) or is
reported once for the whole run (a scan without a graph). tests/test_validate.py compares the
two on every corruption it makes and on a real build with problems on every episode
(test_real_builds_validate_clean)."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from pp_r2r.cli import cli
from pp_r2r.validate import format_json, parallel, validate_dataset
from pp_r2r.validate.registry import CHECKS, Check

from test_validate import VAL, Dataset, make, multi_inputs, rules  # noqa: F401 (a fixture)


@pytest.fixture
def two_scans(multi_inputs, tmp_path) -> Dataset:
    """The three-scan build with one deletion per episode: val_seen holds house 7 and kite 8."""
    return make(multi_inputs, tmp_path, deletions=1)


def reports(ds: Dataset) -> tuple[str, str]:
    """The JSON reports of one process and of two."""
    return tuple(format_json(ds.validate(annotations=None, workers=w)) for w in (1, 2))


def test_scans_are_taken_whole_and_largest_first():
    items = [(scan, k) for k, scan in enumerate("aabacccd")] + [(None, 8), (None, 9)]
    groups = parallel.scan_groups(items)
    assert sorted(k for g in groups for k in g) == list(range(10))
    # by size: a (3), c (3), the two without a scan (2), then b and d (1 each), ties in order
    assert groups == [[0, 1, 3], [4, 5, 6], [8, 9], [2], [7]]


def test_each_group_is_taken_once():
    import multiprocessing

    counter = multiprocessing.get_context("fork").Value("i", 0)
    groups = [[0], [1], [2]]
    first = parallel._taken(counter, groups)
    assert next(first) == [0]
    assert list(parallel._taken(counter, groups)) == [[1], [2]]  # another process, the rest
    assert list(first) == []


def test_a_clean_build_is_valid_with_workers(two_scans):
    one, two = reports(two_scans)
    assert one == two and validate_dataset(two_scans.dir, workers=2).valid


def test_a_duplicate_id_across_the_processes_is_found(two_scans):
    # the kite's episode given the id of the house's (each scan may go to another process)
    entries = []
    two_scans.edit(VAL, lambda es: (entries.extend(es), es[1].update(path_id=es[0]["path_id"])))
    assert {e["scan"] for e in entries} == {"house", "kite"}
    one, two = reports(two_scans)
    assert one == two
    report = two_scans.validate(workers=2)
    assert {"duplicate_id", "id_scheme"} <= rules(report)


def test_a_scan_without_a_graph_is_reported_once(two_scans):
    # the kite's connectivity file gone: its episode and its table record name it
    (two_scans.connectivity / "kite_connectivity.json").unlink()
    one, two = reports(two_scans)
    assert one == two
    report = two_scans.validate(workers=2)
    assert sum(p.rule == "unknown_scan" for p in report.problems) == 1
    assert report.scans_checked == validate_dataset(
        two_scans.dir, connectivity=two_scans.connectivity, workers=1).scans_checked == 2


def test_entries_whose_schema_fails_count_the_same(two_scans):
    two_scans.edit(VAL, lambda es: es[0].update(distance="far"))
    one, two = reports(two_scans)
    assert one == two and '"schema"' in one


def test_no_check_may_require_an_in_order_rule(monkeypatch):
    parallel._check_registry()  # the registry as it is keeps the rule
    planted = Check("planted", "entry", lambda s: None, ("walk",), ("duplicate_id",), False)
    monkeypatch.setitem(CHECKS, "entry", [*CHECKS["entry"], planted])
    with pytest.raises(AssertionError, match="planted"):
        parallel._check_registry()


def test_auto_shares_out_only_large_datasets_with_graphs(monkeypatch):
    assert parallel.worker_count("auto", parallel.AUTO_MIN_BYTES - 1) == 1
    assert parallel.worker_count("auto", parallel.AUTO_MIN_BYTES) >= 1
    assert parallel.worker_count("auto", parallel.AUTO_MIN_BYTES, graphs=False) == 1
    assert parallel.worker_count(3, 1) == 3
    monkeypatch.setattr(parallel, "usable", lambda: False)  # no fork, as on Windows
    assert parallel.worker_count(3, 1) == 1


@pytest.mark.parametrize("value", ["0", "two", "-1"])
def test_the_command_refuses_a_bad_worker_count(tmp_path, value):
    r = CliRunner().invoke(cli, ["validate", str(tmp_path), "--workers", value])
    assert r.exit_code == 2
    assert f"Invalid value for '--workers': '{value}' is not auto or a whole number" in r.stderr
