"""What a bot knows: ``beside_model`` finds the very prototypes the model was fitted on."""

from __future__ import annotations

import shutil

import numpy as np
import polars as pl
import pytest

import stages
from pipeline.runner import RunOptions, Runner
from stages.client.knowledge import beside_model, from_tables
from stages.learn.artifact import load
from stages.synth.corpus import write_corpus

MAP = "synth1"


@pytest.fixture(scope="module")
def warehouse(tmp_path_factory):
    """A few synthetic demos run up to the model stage; the versions each stage wrote."""
    corpus = tmp_path_factory.mktemp("corpus")
    write_corpus(corpus, demos=2, frames=600)
    wh = tmp_path_factory.mktemp("wh") / "wh"
    results = Runner(stages.STAGES, RunOptions(warehouse=wh, corpus=corpus, quiet=True,
                                                recordings=False), echo=lambda s: None).run(["model"])
    return wh, {r.name: r.version for r in results}


def _tables(wh, versions):
    prims = pl.read_parquet(wh / "extract" / versions["extract"] / "primitives.parquet")
    cluster = wh / "cluster" / versions["cluster"]
    sits, states = (pl.read_parquet(cluster / f"{t}.parquet").filter(pl.col("map") == MAP)
                    for t in ("situations", "states"))
    return prims, sits, states


def test_beside_model_finds_the_prototypes_of_its_warehouse(warehouse):
    wh, versions = warehouse
    folder = wh / "model" / versions["model"] / MAP
    prims, sits, states = _tables(wh, versions)
    assert min(len(prims), len(sits), len(states)) > 0
    k = beside_model(folder)
    assert k.counts() == {"primitives": len(prims), "situations": len(sits),
                          "states": len(states)}
    assert k.map == MAP and k.notes == ()
    # what the arena loads from the same tables (``from_tables``), array for array
    arena = from_tables(load(folder), MAP, prims, sits, states)
    for name in ("primitives", "situation_ids", "situation_vectors", "state_ids", "state_coords"):
        assert np.array_equal(getattr(k, name), getattr(arena, name), equal_nan=True), name
    assert beside_model(folder / "model.json").counts() == k.counts()  # its model.json as well


def test_a_model_folder_outside_a_warehouse_degrades_and_says_why(warehouse, tmp_path):
    wh, versions = warehouse
    loose = shutil.copytree(wh / "model" / versions["model"] / MAP, tmp_path / "v" / MAP)
    k = beside_model(loose)
    assert k.counts() == {"primitives": 0, "situations": 0, "states": 0}
    assert "no manifest naming a complete cluster version" in k.notes[0]
    assert any("direct steering" in n for n in k.notes)
    assert len(k.waypoints) == load(loose).meta["n_waypoints"]  # the model itself still loads


def test_an_incomplete_upstream_version_is_not_read(warehouse, tmp_path):
    """A cluster folder without its manifest is no version: no prototypes from it."""
    wh, versions = warehouse
    copy = tmp_path / "wh"
    for stage in ("extract", "cluster", "model"):
        shutil.copytree(wh / stage / versions[stage], copy / stage / versions[stage])
    (copy / "cluster" / versions["cluster"] / "manifest.json").unlink()
    k = beside_model(copy / "model" / versions["model"] / MAP)
    assert k.counts() == {"primitives": 0, "situations": 0, "states": 0}
