"""The whole pipeline on a few synthetic demos: runs on a fresh clone without ../shared."""

from __future__ import annotations

import pytest

from stages.synth.corpus import write_corpus

from .test_pipeline_e2e import DEFAULT, assert_recordings_ok, runner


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
