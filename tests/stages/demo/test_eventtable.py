"""The events table merge: Python rows and compiled blocks in stream order, nulls and types."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from schemas.ingest import EVENTS
from stages.demo.eventtable import Coded, Nullable, events_columns


def _plain(cols: dict[str, pa.Array]) -> dict[str, list]:
    return {name: (c.cast(pa.string()) if pa.types.is_dictionary(c.type) else c).to_pylist()
            for name, c in cols.items()}


def test_rows_and_blocks_come_out_in_stream_order_with_their_nulls():
    """Rows at stream positions 10 and 40, a block at 5, 20 and 40, another at 30: sorted by
    position, a row before a block at the same position; each field null where its part
    left it out or marked it null, numbers in the schema's types."""
    rows = [(1, "print", {"client": 0, "text": "hello", "level": 2}),
            (3, "obituary", {"attacker": -1, "target": 1, "means": "lava", "text": "x"})]
    sounds = pa.array(["a.wav", "b.wav"], pa.string())
    block = (np.array([5, 20, 40]), {
        "frame": np.array([0, 2, 3]), "kind": Coded(np.array([0, 0, 0]), pa.array(["sound"])),
        "text": Coded(np.array([1, -1, 0]), sounds),
        "index": Nullable(np.array([7, 8, 9]), np.array([False, True, False])),
        "x": Nullable(np.array([1.5, 0.0, -2.25]), np.array([False, True, False]))})
    other = (np.array([30]), {"frame": np.array([2]), "kind": Coded(np.array([0]), pa.array(["pickup"])),
                              "item": Coded(np.array([0]), pa.array(["Railgun"])), "client": np.array([4])})
    cols = events_columns(rows, [10, 40], [block, other])
    got = _plain(cols)
    assert got["kind"] == ["sound", "print", "sound", "pickup", "obituary", "sound"]
    assert got["frame"] == [0, 1, 2, 2, 3, 3]
    assert got["text"] == ["b.wav", "hello", None, None, "x", "a.wav"]
    assert got["client"] == [None, 0, None, 4, None, None]
    assert got["index"] == [7, None, None, None, None, 9]
    assert got["x"] == [1.5, None, None, None, None, -2.25]
    assert got["means"] == [None, None, None, None, "lava", None]
    assert got["item"] == [None, None, None, "Railgun", None, None]
    assert got["attacker"] == [None, None, None, None, -1, None]
    types = {f.name: f.type for f in EVENTS}
    for name, c in cols.items():
        want = types[name]
        assert (c.type.value_type if pa.types.is_dictionary(c.type) else c.type) == want, name


def test_python_rows_alone_keep_their_order_and_no_rows_give_empty_columns():
    rows = [(5, "layout", {"text": "a"}), (2, "print", {"text": "b", "level": 1})]
    got = _plain(events_columns(rows, [9, 3], []))  # (no blocks: added order is stream order)
    assert got["frame"] == [5, 2] and got["kind"] == ["layout", "print"]
    assert got["level"] == [None, 1]
    empty = events_columns([], [], [])
    assert all(len(c) == 0 for c in empty.values()) and set(empty) == set(EVENTS.names) - {"demo_id"}


def test_a_value_out_of_its_columns_range_is_an_error():
    with pytest.raises(OverflowError, match="client"):
        events_columns([(0, "print", {"client": 40_000})], [0], [])
