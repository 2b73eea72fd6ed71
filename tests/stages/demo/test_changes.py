"""change_rows: which entity rows the ``entities`` table keeps, on planted frames."""

from __future__ import annotations

import numpy as np

from stages.demo.changes import change_rows
from stages.demo.delta import E, ENTITY_FIELDS


def _rows(spec):
    """(frame, number, x, event, fresh) per every-row entity row -> scan-like arrays, one
    state per row."""
    spec = np.array(spec, np.int64).reshape(-1, 5)
    states = np.zeros((len(spec), len(ENTITY_FIELDS)), np.int32)
    states[:, E["origin_x"]], states[:, E["event"]] = spec[:, 2], spec[:, 3]
    return (spec[:, 0], spec[:, 1], states, np.arange(len(spec), dtype=np.int32),
            spec[:, 4].astype(bool))


def _changes(frames, spec, pose=None):
    frame, number, states, row_state, fresh = _rows(spec)
    pose = (np.zeros(0, np.int32), np.zeros((0, 0), np.int64)) if pose is None else pose
    src, removed, at = change_rows(np.array(frames, np.int64), frame, number, states, row_state, fresh,
                                   pose)
    return [(int(f), int(number[s]), bool(r)) for f, s, r in zip(at, src, removed)], src


def test_appear_change_leave_and_return():
    spec = [(10, 1, 0, 0, 1), (10, 2, 0, 0, 1),
            (11, 1, 0, 0, 0), (11, 2, 8, 0, 1), (11, 3, 0, 0, 1),  # 2 moves, 3 appears
            # frame 12 has no entities: all three leave
            (13, 1, 0, 0, 1)]                                      # 1 is back
    got, _ = _changes([10, 11, 12, 13], spec)
    assert got == [(10, 1, False), (10, 2, False), (11, 2, False), (11, 3, False),
                   (12, 1, True), (12, 2, True), (12, 3, True), (13, 1, False)]


def test_an_event_is_a_change_and_so_is_its_end():
    spec = [(1, 5, 0, 0, 1), (2, 5, 0, 7, 1), (3, 5, 0, 7, 0), (4, 5, 0, 0, 1)]
    got, _ = _changes([1, 2, 3, 4], spec)  # frame 3 carries the state over: its event is 0
    assert got == [(1, 5, False), (2, 5, False), (3, 5, False)]


def test_a_fresh_delta_that_changes_nothing_is_dropped():
    got, _ = _changes([1, 2], [(1, 5, 16, 0, 1), (2, 5, 16, 0, 1)])
    assert got == [(1, 5, False)]


def test_a_pose_counts_as_columns():
    spec = [(1, 5, 0, 0, 1), (2, 5, 0, 0, 1), (3, 5, 0, 0, 1), (4, 5, 0, 0, 1)]
    poses = np.array([[0, 8], [0, 8], [0, 16]], np.int64)  # a .mvd2 player moved in frame 3
    got, _ = _changes([1, 2, 3, 4], spec, (np.array([0, 1, 2, -1], np.int32), poses))
    assert got == [(1, 5, False), (3, 5, False), (4, 5, False)]  # frame 4: no pose, its state


def test_a_frame_without_frames_rows_keeps_every_row():
    spec = [(1, 5, 0, 0, 1), (2, 5, 0, 0, 1), (3, 5, 0, 0, 1)]
    got, _ = _changes([1, 3], spec)  # frame 2 is not in ``frames``
    assert got == [(1, 5, False), (2, 5, False)]


def test_rows_out_of_order_are_ordered_first():
    spec = [(2, 5, 0, 0, 1), (1, 6, 0, 0, 1), (1, 5, 0, 0, 1)]
    got, src = _changes([1, 2], spec)
    assert got == [(1, 5, False), (1, 6, False), (2, 6, True)]
    assert src.tolist() == [2, 1, 1]  # rows of the input as given
