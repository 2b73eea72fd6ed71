"""fresh_folders on toy stages: the current versions, or one error naming the stale stage."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.errors import PipelineError
from pipeline.executor import ExecutorSpec
from pipeline.fresh import fresh_folders
from pipeline.runner import RunOptions, Runner

from .toy import STAGES, write_corpus


def make(tmp_path: Path, corpus: Path | None, sets=()) -> Runner:
    opts = RunOptions(warehouse=tmp_path / "wh", corpus=corpus, sets=tuple(sets), quiet=True,
                      executor=ExecutorSpec("process", 1))
    return Runner(STAGES, opts, echo=lambda s: None)


def test_the_run_versions_of_the_stage_and_its_upstream(tmp_path):
    corpus = write_corpus(tmp_path / "corpus")
    results = make(tmp_path, corpus).run(["scale"])
    folders = fresh_folders(make(tmp_path, None), ["scale"])  # the corpus of the last run
    assert list(folders) == ["load", "scale"]
    assert {n: p.name for n, p in folders.items()} == {r.name: r.version for r in results}


def test_a_changed_param_a_missing_stage_or_no_warehouse_is_one_error(tmp_path):
    corpus = write_corpus(tmp_path / "corpus")
    make(tmp_path, corpus).run(["scale"])
    with pytest.raises(PipelineError, match=r"stage scale is stale \(params changed: factor\)"):
        fresh_folders(make(tmp_path, corpus, ["scale.factor=3"]), ["scale"])
    with pytest.raises(PipelineError, match=r"stage sum is missing .*pipeline run sum"):
        fresh_folders(make(tmp_path, corpus), ["sum"])
    with pytest.raises(PipelineError, match="no warehouse at"):
        fresh_folders(make(tmp_path / "elsewhere", corpus), ["scale"])
    (corpus / "f9.txt").write_text("1 2 3")
    with pytest.raises(PipelineError, match=r"stage load is stale \(corpus changed\)"):
        fresh_folders(make(tmp_path, corpus), ["scale"])


def test_it_writes_nothing_into_the_warehouse(tmp_path):
    corpus = write_corpus(tmp_path / "corpus")
    make(tmp_path, corpus).run(["scale"])
    wh = tmp_path / "wh"
    before = {p: p.stat().st_mtime_ns for p in wh.rglob("*")}
    fresh_folders(make(tmp_path, corpus), ["scale"])
    assert {p: p.stat().st_mtime_ns for p in wh.rglob("*")} == before
