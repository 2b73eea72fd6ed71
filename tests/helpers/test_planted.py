"""The planted-walk builder the evaluate tests rely on."""

from __future__ import annotations

from tests.helpers.planted import walk


def test_walk_builder_dwells_and_marks_departures():
    w = walk("d", [4, 5], dwell=2)
    assert w.get_column("waypoint").to_list() == [4, 4, 5, 5]
    assert w.get_column("primitive").to_list() == [0, 1, 0, 1]
