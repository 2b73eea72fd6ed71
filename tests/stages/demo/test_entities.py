"""expand_entities: the changes table rebuilds the every-row table of every shared demo."""

from __future__ import annotations

from pathlib import Path

import polars as pl
import pytest

from stages.demo import count_entities, entities_at, expand_entities
from stages.demo.dm2 import decode_dm2
from stages.demo.mvd2 import decode_mvd2
from stages.demo.reader import read_demo

#: rows of the every-row ``entities`` table at 910c8cd (one per entity per frame)
EVERY_ROW = {
    "3zb2ctf.dm2": 26231, "aqtion-doors-guide.dm2": 4517, "aqtion-double-jumping-guide.dm2": 55198,
    "aqtion-jumping-guide.dm2": 48507, "aqtion-ladder-guide.dm2": 86908, "libq2-test.dm2": 828,
    "libq2-testduel.dm2": 68749, "lights-base3.dm2": 111026, "q2demo-test.mvd2": 110304,
    "q2demo-test10.dm2": 238, "qase-q2dm1.dm2": 108778,
}


def _every_row(path: Path) -> pl.DataFrame:
    """The decoder's every-row table, as the ingest stage wrote it before (plain text)."""
    decode = decode_mvd2 if path.suffix == ".mvd2" else decode_dm2
    table = decode(path.read_bytes()).entities_table("x", every_row=True)
    return pl.from_arrow(table).drop("removed").with_columns(pl.col("demo_id").cast(pl.String))


@pytest.mark.corpus
def test_expansion_equals_every_row_table(corpus_dir: Path):
    kept = 0
    for name, rows in EVERY_ROW.items():
        path = corpus_dir / name
        tables = read_demo(path, demo_id="x")
        changes = pl.from_arrow(tables["entities"])
        every = _every_row(path)
        assert every.height == rows, name
        frames = pl.from_arrow(tables["frames"])
        assert expand_entities(changes, frames).equals(every), name
        assert count_entities(changes, frames)["rows"].to_list() == [rows], name
        some = frames.select("demo_id", "frame").unique().sort("frame").gather_every(7)
        assert entities_at(changes, some).equals(every.join(some, on=["demo_id", "frame"], how="semi")), name
        first = changes.filter(pl.col("frame") == changes["frame"].min())
        assert first["number"].to_list() == every.filter(
            pl.col("frame") == every["frame"].min())["number"].to_list(), name  # a keyframe
        kept += changes.height
    assert kept <= 0.3 * sum(EVERY_ROW.values())


@pytest.mark.corpus
def test_expansion_is_lazy_when_asked_and_says_where_entities_left(corpus_dir: Path):
    tables = read_demo(corpus_dir / "libq2-testduel.dm2", demo_id="x")
    changes = pl.from_arrow(tables["entities"])
    gone = changes.filter("removed").row(0, named=True)
    every = expand_entities(changes.lazy(), pl.from_arrow(tables["frames"]).lazy()).collect()
    frames = sorted(set(tables["frames"]["frame"].to_pylist()))
    before = frames[frames.index(gone["frame"]) - 1]
    at = every.filter(pl.col("number") == gone["number"])["frame"].to_list()
    assert gone["frame"] not in at and before in at


def test_entities_at_by_hand_two_demos_a_leaving_and_a_return():
    """Entity 3 of demo "a" appears at frame 10, moves at 12, leaves at 13 and is back at 15;
    entity 5 appears at 11; demo "b" has one entity. Asked at 9 (before any row), 12, 13, 14
    and 16 of "a" and 10 of "b": each entity's last row at or before, none where it left."""
    changes = pl.DataFrame({
        "demo_id": ["a", "a", "a", "a", "a", "b"],
        "frame": [10, 11, 12, 13, 15, 4],
        "number": [3, 5, 3, 3, 3, 1],
        "origin_x": [1.0, 50.0, 2.0, 2.0, 3.0, 7.0],
        "removed": [False, False, False, True, False, False],
    }, schema_overrides={"frame": pl.Int32, "number": pl.Int16})
    asked = pl.DataFrame({"demo_id": ["a"] * 5 + ["b", "c"], "frame": [16, 9, 12, 13, 14, 10, 1]})
    got = entities_at(changes, asked)
    assert got.columns == ["demo_id", "frame", "number", "origin_x"]
    assert got.schema["frame"] == pl.Int32 and got.schema["number"] == pl.Int16
    assert got.rows() == [("a", 12, 3, 2.0), ("a", 12, 5, 50.0), ("a", 13, 5, 50.0),
                          ("a", 14, 5, 50.0), ("a", 16, 3, 3.0), ("a", 16, 5, 50.0),
                          ("b", 10, 1, 7.0)]
    asked = asked.with_columns(pl.col("frame").cast(pl.Int32))
    every = expand_entities(changes, asked.filter(pl.col("demo_id") != "c"))
    assert got.equals(every.join(asked, on=["demo_id", "frame"], how="semi"))
