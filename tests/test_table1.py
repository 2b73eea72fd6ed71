"""Table 1 as the 2004 paper ran it, end to end: the embedded corpus a fresh clone's ``make
all`` runs, and the shared corpus with its maps.

The thresholds are issue 30's acceptance. The paper solved 45 of its 48 shown runs (0.94);
a random walk or the trail alone, which know nothing of the task, must stay below half.
"""

from __future__ import annotations

from pathlib import Path

import polars as pl
import pytest

import stages
from pipeline.context import read_table
from pipeline.executor import ExecutorSpec
from pipeline.params import REPO_PARAMS
from pipeline.runner import RunOptions, Runner

pytestmark = pytest.mark.slow

#: the maps of the shared corpus whose demos have pickups
WITH_PICKUPS = {"q2dm1", "q2rdm2", "base3", "terminal", "urbanjungle"}


def _run(wh: Path, corpus: Path | None, maps: list[Path] | None = None) -> dict[str, pl.DataFrame]:
    opts = RunOptions(warehouse=wh, corpus=corpus, params_file=REPO_PARAMS, quiet=True,
                      inputs={"maps": maps} if maps else {},
                      executor=ExecutorSpec("process", 2, cold_start_s=0))
    runner = Runner(stages.STAGES, opts, echo=lambda s: None, default_corpus=stages.default_corpus)
    runner.run(["evaluate"], embedded=corpus is None)
    version = (wh / "evaluate" / "latest").read_text().strip()
    return {t: pl.from_arrow(read_table(wh / "evaluate" / version, t))
            for t in ("metrics", "runs", "potentials")}


def _pooled(metrics: pl.DataFrame, m: str, metric: str) -> dict[str, float]:
    rows = metrics.filter((pl.col("map") == m) & (pl.col("metric") == metric)
                          & (pl.col("test_demo") == "all"))
    return dict(rows.select("model", "value").iter_rows())


@pytest.fixture(scope="module")
def embedded(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("embedded") / "wh", None)


def test_the_embedded_corpus_solves_the_papers_table_1(embedded):
    solved = _pooled(embedded["metrics"], "synth1", "table1_paper_solved")
    assert solved["potential_field"] >= 0.94
    assert solved["random_walk"] < 0.5 and solved["pheromone_only"] < 0.5
    assert solved["shortest_path"] == 1.0
    runs = embedded["runs"].filter((pl.col("protocol") == "paper")
                                   & (pl.col("model") == "potential_field"))
    assert set(runs["spawn"]) == {1, 2, 3, 4} and runs["task"].n_unique() == 20
    ratio = runs.filter(pl.col("solved")).select(pl.col("time_s") / pl.col("human_s")).to_series()
    assert ratio.median() <= 2.0
    # the fields kept are those of the tasks whose field bot failed, and only those
    failed = set(runs.filter(~pl.col("solved"))["task"])
    assert set(embedded["potentials"]["task"]) == failed


def test_the_embedded_corpus_goal_free_walks_go_for_items_as_the_humans_do(embedded):
    m = embedded["metrics"]
    rate = _pooled(m, "synth1", "pickup_rate_ratio")["potential_field"]
    assert 0.7 <= rate <= 1.4
    jsd = _pooled(m, "synth1", "next_item_jsd")
    assert jsd["potential_field"] < jsd["random_walk"]


@pytest.mark.corpus
@pytest.mark.maps
def test_the_shared_corpus_reports_the_paper_protocol_on_every_map_with_pickups(
        tmp_path_factory, corpus_dir, maps_dir):
    out = _run(tmp_path_factory.mktemp("shared") / "wh", corpus_dir, [maps_dir])
    paper = out["runs"].filter(pl.col("protocol") == "paper")
    assert set(paper["map"]) >= WITH_PICKUPS
    for m in WITH_PICKUPS:
        assert "potential_field" in _pooled(out["metrics"], m, "table1_paper_solved"), m
    assert _pooled(out["metrics"], "q2dm1", "table1_paper_solved")["potential_field"] >= 0.75
