"""The real pipeline, all six stages, on the shared corpus: caching end to end."""

from __future__ import annotations

import dataclasses

import pytest

import stages
from pipeline.status import status
from tests.helpers.runs import DEFAULT, assert_recordings_ok, runner

pytestmark = [pytest.mark.corpus, pytest.mark.slow]


@pytest.fixture(scope="module")
def warehouse(tmp_path_factory, corpus_dir):
    wh = tmp_path_factory.mktemp("e2e") / "wh"
    results = runner(wh, corpus_dir).run([])
    assert [r.state for r in results] == ["ran"] * len(DEFAULT)
    return wh, {r.name: r.version for r in results}


def test_second_run_runs_nothing(warehouse, corpus_dir):
    wh, versions = warehouse
    again = runner(wh, corpus_dir).run([])
    assert {r.name: r.state for r in again} == {s.name: "cached" for s in DEFAULT}
    assert {r.name: r.version for r in again} == versions
    assert {s["name"]: s["state"] for s in status(runner(wh, corpus_dir))["stages"]} == \
        {s.name: "fresh" if s.default else "missing" for s in stages.STAGES}


def test_cluster_param_change_spares_ingest_and_extract(warehouse, corpus_dir):
    wh, versions = warehouse
    cluster = next(s for s in stages.STAGES if s.name == "cluster")
    seed = dataclasses.asdict(cluster.params())["seed"]
    res = runner(wh, corpus_dir, sets=[f"cluster.seed={seed + 1}"]).run(["cluster", "graph"])
    got = {r.name: (r.state, r.version) for r in res}
    assert got["ingest"] == ("cached", versions["ingest"])
    assert got["extract"] == ("cached", versions["extract"])
    assert got["cluster"][0] == "ran" and got["cluster"][1] != versions["cluster"]
    assert got["graph"][0] == "ran" and got["graph"][1] != versions["graph"]
    st = {s["name"]: s for s in status(runner(wh, corpus_dir))["stages"]}
    assert st["ingest"]["state"] == "fresh" and st["cluster"]["state"] == "stale"


def test_every_stage_wrote_a_recording_and_evaluate_a_report(warehouse, corpus_dir):
    assert_recordings_ok(warehouse[0], corpus_dir)
