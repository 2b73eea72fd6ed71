"""The whole pipeline on a few synthetic demos: runs on a fresh clone without ../shared."""

from __future__ import annotations

import polars as pl
import pytest

import stages
from stages.synth.corpus import write_corpus
from tests.helpers.runs import DEFAULT, assert_recordings_ok, runner

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    corpus = tmp_path_factory.mktemp("synth")
    write_corpus(corpus, demos=3, frames=600)
    wh = tmp_path_factory.mktemp("wh") / "wh"
    results = runner(wh, corpus).run([])
    assert [r.state for r in results] == ["ran"] * len(DEFAULT)
    return wh, corpus


def test_every_stage_records_and_rerun_verifies_it(synthetic):
    assert_recordings_ok(*synthetic)


def _outputs(wh, results) -> dict:
    """Every table and declared file of every stage of a run, by stage."""
    from pipeline.context import read_table

    out = {}
    for r in results:
        stage = next(s for s in stages.STAGES if s.name == r.name)
        folder = wh / r.name / r.version
        out[r.name] = {t: read_table(folder, t, schema) for t, schema in stage.outputs.items()}
        for pattern in stage.files.values():
            for f in sorted(folder.glob(pattern)):
                out[r.name][str(f.relative_to(folder))] = f.read_bytes()
    return out


def test_the_whole_pipeline_on_a_dask_cluster_gives_the_inline_tables(synthetic, tmp_path):
    """Per-item, per-map and per-fold work (ingest, cluster, model, evaluate) goes
    through the executor; on two Dask workers, shared with a pool process and inline,
    every table and file must come out the same (and so the same run twice)."""
    from pipeline.executor import ExecutorSpec

    wh, corpus = synthetic
    base = runner(wh, corpus).run([])  # the fixture's run: this process and a pool's
    inline = runner(tmp_path / "inline", corpus, executor=ExecutorSpec("process", 1)).run([])
    dask = runner(tmp_path / "dask", corpus, executor=ExecutorSpec("dask", 2)).run([])
    assert [r.state for r in dask] == ["ran"] * len(DEFAULT)
    assert {r.name: r.version for r in dask} == {r.name: r.version for r in inline} == \
        {r.name: r.version for r in base}
    want = _outputs(wh, base)
    for name, results, root in (("inline", inline, tmp_path / "inline"),
                                ("dask", dask, tmp_path / "dask")):
        got = _outputs(root, results)
        for stage, items in want.items():
            assert set(got[stage]) == set(items), (name, stage)
            for key, value in items.items():
                other = got[stage][key]
                same = (value.schema.equals(other.schema, check_metadata=True)  # NaN == NaN
                        and pl.from_arrow(value).equals(pl.from_arrow(other))) \
                    if hasattr(value, "schema") else value == other
                assert same, f"{name}: {stage}/{key} differs from the pool run"
