"""The acceptance run of ``pipeline export`` on the shared real-demo corpus: Rerun's own
importer loads it one recording per episode, and the episodes are extract's trajectories."""

from __future__ import annotations

import json

import polars as pl
import pytest

from stages.export.run import export
from tests.helpers.export import assert_rerun_loads, data, episodes, info, living, runner

pytestmark = [pytest.mark.slow, pytest.mark.corpus]


@pytest.fixture(scope="module")
def exported(corpus_dir, tmp_path_factory):
    root = tmp_path_factory.mktemp("export-corpus")
    runner(root / "wh", corpus_dir).run(["cluster"])
    out = root / "lerobot"
    export(runner(root / "wh"), out, "lerobot", workers=2)
    return root / "wh", out


def test_the_episodes_are_the_living_trajectories_of_states(exported):
    wh, out = exported
    gold = living(wh)
    lengths = gold.group_by("segment", maintain_order=True).len()["len"].to_list()
    assert info(out)["total_episodes"] == len(lengths) and info(out)["total_frames"] == gold.height
    assert episodes(out).sort("episode_index")["length"].to_list() == lengths
    d = data(out)
    assert d.group_by("episode_index", maintain_order=True).len()["len"].to_list() == lengths


def test_stats_means_equal_a_polars_recomputation(exported):
    _, out = exported
    stats = json.loads((out / "meta" / "stats.json").read_text())
    d = data(out)
    for key in ("observation.state", "action"):
        n = info(out)["features"][key]["shape"][0]
        means = [d[key].arr.get(i).cast(pl.Float64).fill_nan(None).mean() for i in range(n)]
        assert stats[key]["mean"] == pytest.approx(means, rel=1e-9, abs=1e-9), key


def test_rerun_loads_one_recording_per_episode_and_verifies(exported, tmp_path):
    _, out = exported
    assert len(assert_rerun_loads(out, tmp_path / "corpus.rrd")) == info(out)["total_episodes"]
