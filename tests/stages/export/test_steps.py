"""One data file's steps from planted extract, cluster and ingest tables."""

from __future__ import annotations

import numpy as np
import polars as pl
import pyarrow as pa
import pytest

from stages.export import plan, steps

I16, I32 = pl.Int16, pl.Int32


def write(folder, name, df):
    folder.mkdir(parents=True, exist_ok=True)
    df.write_parquet(folder / f"{name}.parquet")


@pytest.fixture
def src(tmp_path) -> steps.Sources:
    # demo a: segment 0 (frames 10-12), a teleport to segment 1 (13-14), dead segment 2 (15);
    # demo b (another player's frames, outside the file's episodes)
    key = pl.DataFrame({"demo_id": ["a"] * 6 + ["b"], "client": [0] * 7,
                        "frame": [10, 11, 12, 13, 14, 15, 10]}, schema_overrides={"client": I16, "frame": I32})
    seg = pl.Series("segment", [0, 0, 0, 1, 1, 2, 3])
    states = key.with_columns(
        seg, pl.lit("q2dm1").alias("map"), (pl.col("frame") / 10).alias("time_s"),
        pl.Series("break_reason", ["start", None, None, "teleport", None, "death", "start"]),
        pl.Series("x", [0.0, 10.0, 30.0, 500.0, 520.0, 520.0, 0.0], pl.Float32),
        pl.lit(0.0, pl.Float32).alias("y"), pl.lit(0.0, pl.Float32).alias("z"),
        pl.Series("alive", [True] * 5 + [False, True]),
        pl.Series("health", [100, 90, 80, 80, 70, 0, 100], I16), pl.lit(5, I16).alias("armor"),
        pl.Series("inventory", [["Railgun"], [], ["Railgun", "Blaster"], [], [], [], ["Blaster"]]))
    actions = key.with_columns(
        seg, *(pl.Series(c, np.arange(7) + k, pl.Float32) for k, c in
               enumerate(["forward", "side", "up", "yaw", "pitch"])),
        pl.Series("primitive", [3, 4, None, 7, None, None, 1], I32))
    places = key.with_columns(seg, pl.Series("waypoint", [1, 2, None, 4, 5, 5, 0], I32),
                              pl.Series("situation", [0, 0, 0, 1, 1, 1, 0], I32))
    frames = key.with_columns(pl.Series("yaw", [350.0, 10.0, 190.0, 0.0, 90.0, 0.0, 0.0], pl.Float32),
                              pl.lit(0.0, pl.Float32).alias("pitch"))
    write(tmp_path / "extract", "states", states)
    write(tmp_path / "extract", "actions", actions)
    write(tmp_path / "cluster", "assignments", places)
    write(tmp_path / "ingest", "frames", frames)
    return steps.Sources(tmp_path / "ingest", tmp_path / "extract", tmp_path / "cluster")


def episodes_of_a(src) -> pl.DataFrame:
    eps = plan.episodes(src.scan("extract", "states"))
    return eps.filter(pl.col("demo_id") == "a").with_columns(pl.Series("task_index", [0, 2]))


def test_steps_join_states_actions_places_and_view_angles(src):
    df = steps.build(src, episodes_of_a(src))
    assert df["episode_index"].to_list() == [0, 0, 0, 1, 1]
    assert df["frame_index"].to_list() == [0, 1, 2, 0, 1]
    assert df["index"].to_list() == [0, 1, 2, 3, 4]
    assert df["timestamp"].to_list() == pytest.approx([0.0, 0.1, 0.2, 0.0, 0.1])
    assert df["task_index"].to_list() == [0, 0, 0, 2, 2]
    # the velocity into each frame (out of the first), never across the teleport
    assert df["vel_x"].to_list() == pytest.approx([100.0, 100.0, 200.0, 200.0, 200.0])
    assert df["yaw"].to_list() == pytest.approx([-10.0, 10.0, -170.0, 0.0, 90.0])
    assert df["forward"].to_list() == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert df["turn_yaw"].to_list() == [3.0, 4.0, 5.0, 6.0, 7.0]
    assert df["waypoint"].to_list() == [1, 2, None, 4, 5]
    assert df["health"].to_list() == [100, 90, 80, 80, 70]


def test_vectors_and_the_lerobot_table(src):
    df = steps.build(src, episodes_of_a(src))
    items = ("Blaster", "Railgun")
    names = steps.state_names(items)
    vecs = steps.vectors(df, items)
    state = vecs["observation.state"]
    assert state.shape == (5, len(names)) and state.dtype == np.float32
    assert state[:, names.index("inventory.Railgun")].tolist() == [1, 0, 1, 0, 0]
    assert state[:, names.index("inventory.Blaster")].tolist() == [0, 0, 1, 0, 0]
    assert np.isnan(state[2, names.index("waypoint")])
    assert state[:, names.index("situation")].tolist() == [0, 0, 0, 1, 1]
    assert vecs["action"][:, steps.ACTION_NAMES.index("up")].tolist() == [2, 3, 4, 5, 6]
    assert vecs["action.primitive"].tolist() == [3, 4, -1, 7, -1]
    table = steps.lerobot(df, vecs)
    assert table.schema.field("observation.state").type == pa.list_(pa.float32(), len(names))
    assert table.schema.field("action").type == pa.list_(pa.float32(), 5)
    assert table.column("episode_index").type == pa.int64()
    assert table.column("frame_index").to_pylist() == [0, 1, 2, 0, 1]
