"""The real pipeline, all six stages, on the shared corpus: caching end to end."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

import stages
from pipeline.context import read_table
from pipeline.executor import ExecutorSpec
from pipeline.params import REPO_PARAMS
from pipeline.runner import RunOptions, Runner
from pipeline.status import status

pytestmark = pytest.mark.corpus

#: what a run that names no stage runs (opt-in stages, the arena, only when named)
DEFAULT = tuple(s for s in stages.STAGES if s.default)


# (a pool for every batch of more than one job, as small as the test corpora are)
def runner(wh: Path, corpus: Path, sets=(), executor=ExecutorSpec("process", 2, cold_start_s=0)) -> Runner:
    opts = RunOptions(warehouse=wh, corpus=corpus, sets=tuple(sets), params_file=REPO_PARAMS,
                      quiet=True, executor=executor)
    return Runner(stages.STAGES, opts, echo=lambda s: None)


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


def assert_recordings_ok(wh: Path, corpus: Path) -> None:
    """Every stage wrote a recording that rerun's own checker loads, and none failed.

    A failed recording is only a warning in a user's run (the tables stand), so
    this is where a rerun-sdk change that breaks a view is caught.
    """
    st = [s for s in status(runner(wh, corpus))["stages"] if s["state"] != "missing"]
    assert {s["name"] for s in st} >= {s.name for s in DEFAULT}
    rerun = Path(sys.executable).with_name("rerun")
    for s in st:
        m = json.loads((Path(s["path"]) / "manifest.json").read_text())
        warnings = m["warnings"] + m["recording_warnings"]
        assert not [w for w in warnings if w.startswith("recording failed")], (s["name"], warnings)
        assert s["recording"] and Path(s["recording"]).is_file(), s["name"]
        res = subprocess.run([str(rerun), "rrd", "verify", s["recording"]], capture_output=True,
                             text=True, timeout=120)
        assert res.returncode == 0, (s["name"], res.stdout, res.stderr)
    assert Path(next(s for s in st if s["name"] == "evaluate")["report"]).is_file()


def test_every_stage_wrote_a_recording_and_evaluate_a_report(warehouse, corpus_dir):
    assert_recordings_ok(warehouse[0], corpus_dir)


def test_ingest_on_dask_localcluster_equals_local(warehouse, corpus_dir, tmp_path):
    wh, versions = warehouse
    res = runner(tmp_path / "dask", corpus_dir, executor=ExecutorSpec("dask", 2)).run(["ingest"])
    assert res[0].version == versions["ingest"]
    for table in ("demos", "frames", "entities", "events"):
        a = read_table(wh / "ingest" / versions["ingest"], table)
        b = read_table(tmp_path / "dask" / "ingest" / versions["ingest"], table)
        assert a.num_rows == b.num_rows and a.sort_by([("demo_id", "ascending")]).equals(
            b.sort_by([("demo_id", "ascending")])), table
