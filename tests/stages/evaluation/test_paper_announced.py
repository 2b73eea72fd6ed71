"""The paper protocol's announced tasks for the arena: only the announced items, in order, of
segments that took them all (``paper.announced_pickups``)."""

from __future__ import annotations

import polars as pl

from stages.evaluation.paper import announced_pickups


def test_announced_pickups_keep_the_announced_items_in_order_and_drop_failed_runs():
    picks = pl.DataFrame({
        "demo_id": ["a"] * 4 + ["b"] * 2 + ["c"],
        "client": [0] * 7, "frame": [5, 9, 12, 20, 3, 8, 4], "segment": [0] * 7,
        "item": ["Shells", "Armor Shard", "Shells", "Railgun", "Shells", "Bullets", "Cells"]})
    segs = pl.DataFrame({"demo_id": ["a", "b", "c"], "client": [0, 0, 0], "segment": [0, 0, 0],
                         "items": [["Shells", "Railgun"], ["Shells", "Railgun"], ["Cells"]]})
    out = announced_pickups(picks, segs)
    # a: the shard passed over and the second Shells are no goals; b never took its Railgun
    assert out.select("demo_id", "frame", "item").rows() == [
        ("a", 5, "Shells"), ("a", 20, "Railgun"), ("c", 4, "Cells")]
    assert announced_pickups(picks, segs.head(0)).height == 0
