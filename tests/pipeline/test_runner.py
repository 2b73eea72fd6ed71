"""The framework on toy stages: caching, invalidation, corruption, items, locks."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from pipeline.context import read_table
from pipeline.errors import PipelineError
from pipeline.executor import ExecutorSpec
from pipeline.layout import Warehouse
from pipeline.lock import warehouse_lock
from pipeline.runner import RunOptions, Runner
from pipeline.status import status

from .toy import STAGES, write_corpus


def make(tmp_path: Path, **kw) -> Runner:
    corpus = kw.pop("corpus", None) or write_corpus(tmp_path / "corpus")
    opts = RunOptions(warehouse=tmp_path / "wh", corpus=corpus, quiet=True,
                      executor=kw.pop("executor", ExecutorSpec("process", 1)), **kw)
    return Runner(STAGES, opts, echo=lambda s: None)


def states(results):
    return {r.name: r.state for r in results}


def versions(results):
    return {r.name: r.version for r in results}


def total(runner: Runner) -> float:
    wh = runner.wh
    return read_table(wh.version_dir("sum", wh.latest_version("sum")), "total")["total"][0].as_py()


def test_second_run_is_all_cached(tmp_path):
    r = make(tmp_path)
    first = r.run([])
    assert states(first) == {"load": "ran", "scale": "ran", "sum": "ran"}
    assert total(r) == 2 * sum(k * 10 + j for k in range(4) for j in range(5))
    second = r.run([])
    assert states(second) == {"load": "cached", "scale": "cached", "sum": "cached"}
    assert versions(first) == versions(second)


def test_param_change_reruns_the_stage_and_downstream_only(tmp_path):
    first = make(tmp_path).run([])
    second = make(tmp_path, sets=["scale.factor=3"]).run([])
    assert states(second) == {"load": "cached", "scale": "ran", "sum": "ran"}
    v1, v2 = versions(first), versions(second)
    assert v1["load"] == v2["load"] and v1["scale"] != v2["scale"] and v1["sum"] != v2["sum"]
    # both versions are kept until gc
    wh = Warehouse(tmp_path / "wh")
    assert (wh.version_dir("scale", v1["scale"])).is_dir()


def test_single_stage_target_runs_only_its_upstream(tmp_path):
    res = make(tmp_path).run(["scale"])
    assert list(states(res)) == ["load", "scale"]


def test_force_reruns_named_stage_only(tmp_path):
    make(tmp_path).run([])
    res = make(tmp_path, force=True).run(["scale"])
    assert states(res) == {"load": "cached", "scale": "ran"}


def test_corrupted_output_is_detected_and_rebuilt(tmp_path):
    r = make(tmp_path)
    v = versions(r.run([]))
    f = r.wh.version_dir("scale", v["scale"]) / "scaled.parquet"
    data = bytearray(f.read_bytes())
    data[len(data) // 2] ^= 0xFF
    f.write_bytes(bytes(data))
    res = r.run([])
    assert states(res) == {"load": "cached", "scale": "ran", "sum": "cached"}
    assert next(x.reason for x in res if x.name == "scale").startswith("checksum mismatch")
    assert pq.read_table(f).num_rows == 20


def test_missing_manifest_means_incomplete(tmp_path):
    r = make(tmp_path)
    v = versions(r.run([]))
    (r.wh.version_dir("sum", v["sum"]) / "manifest.json").unlink()
    assert states(r.run([]))["sum"] == "ran"


def test_items_are_incremental_and_content_addressed(tmp_path):
    corpus = write_corpus(tmp_path / "corpus", n=3)
    r = make(tmp_path, corpus=corpus)
    r.run([])
    (corpus / "f0.txt").rename(corpus / "renamed.txt")
    (corpus / "copy.txt").write_bytes((corpus / "f1.txt").read_bytes())
    res = r.run([])
    # same content set: the ingest key is unchanged, nothing parsed, nothing downstream reruns
    assert states(res) == {"load": "cached", "scale": "cached", "sum": "cached"}
    (corpus / "new.txt").write_text("1 2 3")
    res = r.run([])
    load = res[0]
    assert load.state == "ran" and load.warnings[0] == "1 of 4 files parsed, 3 from cache"
    assert load.rows["numbers"] == 3 * 5 + 3  # the duplicate collapsed


def test_status_json_shape(tmp_path):
    r = make(tmp_path)
    assert [s["state"] for s in status(r)["stages"]] == ["missing"] * 3
    r.run([])
    data = status(r)
    assert data["warehouse"] == str(tmp_path / "wh")
    assert [s["state"] for s in data["stages"]] == ["fresh"] * 3
    scale = data["stages"][1]
    assert scale["tables"]["scaled"]["rows"] == 20 and Path(scale["tables"]["scaled"]["path"]).exists()
    assert set(scale) >= {"name", "state", "version", "path", "tables", "recording"}
    stale = status(make(tmp_path, sets=["scale.factor=5"]))
    assert [s["state"] for s in stale["stages"]] == ["fresh", "stale", "stale"]
    assert stale["stages"][1]["reason"] == "params changed: factor"


def test_manifest_records_inputs_params_and_checksums(tmp_path):
    r = make(tmp_path)
    v = versions(r.run([]))
    m = json.loads((r.wh.version_dir("load", v["load"]) / "manifest.json").read_text())
    assert len(m["inputs"]) == 4 and all(len(i["sha256"]) == 64 for i in m["inputs"])
    assert m["tables"]["numbers"] == {"path": "numbers/", "rows": 20, "schema": m["tables"]["numbers"]["schema"]}
    assert list(m["files"]) == ["numbers/part-00000.parquet"]  # four items gathered in one part
    s = json.loads((r.wh.version_dir("scale", v["scale"]) / "manifest.json").read_text())
    assert s["params"] == {"factor": 2.0, "seed": 0} and s["upstream"] == {"load": v["load"]}
    assert "note.txt" in s["files"]


def test_bad_parameters_are_user_errors(tmp_path):
    with pytest.raises(PipelineError, match="unknown parameter scale.nope"):
        make(tmp_path, sets=["scale.nope=1"]).run([])
    with pytest.raises(PipelineError, match="scale.seed: expected an integer"):
        make(tmp_path, sets=["scale.seed=abc"]).run([])
    with pytest.raises(PipelineError, match="unknown stage 'bogus'"):
        make(tmp_path, sets=["bogus.x=1"]).run([])


def test_bad_corpus_is_a_user_error(tmp_path):
    with pytest.raises(PipelineError, match="does not exist"):
        make(tmp_path, corpus=tmp_path / "nowhere").run([])
    (tmp_path / "empty").mkdir()
    with pytest.raises(PipelineError, match="holds no demos"):
        make(tmp_path, corpus=tmp_path / "empty").run([])


def test_second_writer_is_refused(tmp_path):
    r = make(tmp_path)
    with warehouse_lock(r.wh.lock):
        with pytest.raises(PipelineError, match="in use by another run"):
            r.run([])


@pytest.mark.slow
def test_process_pool_and_dask_match_inline(tmp_path, monkeypatch):
    inline = make(tmp_path / "a", corpus=write_corpus(tmp_path / "c", n=8))
    inline.run([])
    # (items of 0.3 s and no cold start to wait for: the pool's process can take some)
    monkeypatch.setenv("TOY_SLOW_ITEMS", "0.3")
    pool = make(tmp_path / "b", corpus=tmp_path / "c", executor=ExecutorSpec("process", 2, cold_start_s=0))
    pool.run([])
    monkeypatch.delenv("TOY_SLOW_ITEMS")
    dask = make(tmp_path / "d", corpus=tmp_path / "c", executor=ExecutorSpec("dask", 2))
    dask.run(["load"])
    def numbers(r):
        wh = r.wh
        return read_table(wh.version_dir("load", wh.latest_version("load")), "numbers").sort_by(
            [("file", "ascending"), ("i", "ascending")])
    assert numbers(inline).equals(numbers(pool))
    assert numbers(inline).equals(numbers(dask))
