"""Which entity rows the ``entities`` table keeps: the changes, as the wire has them.

A demo sends an entity again only when it changes (a delta against an earlier frame);
the decoders still know every entity in every frame, and most of those rows repeat
the frame before (items standing still). The table keeps a row where an entity appears,
where any of its columns changes, and where it leaves (``removed``);
``stages.demo.expand_entities`` rebuilds every row from these and the frames.

The frames of a demo, for this, are those of the ``frames`` table and those with
entity rows (a .mvd2 frame with nobody in the game has only the latter); in a frame
without ``frames`` rows every entity row is kept, so the expansion needs no other list.
"""

from __future__ import annotations

import numpy as np

from .arrays import pooled
from .tablekernels import entity_changes


def change_rows(frames: np.ndarray, frame: np.ndarray, number: np.ndarray, states: np.ndarray,
                row_state: np.ndarray, row_fresh: np.ndarray,
                pose: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(entity row each kept row copies, its ``removed`` flag, its frame).

    ``frames``: the ``frames`` table's frames; ``frame``, ``number``, ``states``,
    ``row_state``, ``row_fresh``: every entity row (``DemoColumns.add_entity_arrays``);
    ``pose``: (each entity row's row of the second array, -1 for none; integers some of
    its table columns come from instead of its state: a .mvd2 player's pose), or two
    empty arrays.
    """
    known, seen = distinct(frames).astype(np.int64), distinct(frame).astype(np.int64)
    if within(seen, known).all():  # (a .dm2's always: no sort, no hash table)
        seq_frames, keep_all = known, np.zeros(len(known), bool)
    else:
        seq_frames = np.union1d(known, seen)
        keep_all = ~within(seq_frames, known)
    n = len(frame)
    src, removed, at = pooled(2 * n, np.int32), pooled(2 * n, np.bool_), pooled(2 * n, np.int64)
    pose_row, pose_rows = pose[0].astype(np.int32), np.ascontiguousarray(pose[1], np.int64)
    m = entity_changes(seq_frames, frame, number, states, row_state, row_fresh, pose_row, pose_rows, keep_all,
                       src, removed, at)
    if m >= 0:
        return src[:m], removed[:m], at[:m]
    order = np.lexsort((number, frame))  # (not seen in a real demo; fuzzing makes them)
    m = entity_changes(seq_frames, frame[order], number[order], states, row_state[order],
                       row_fresh[order], pose_row[order] if len(pose_row) else pose_row, pose_rows,
                       keep_all, src, removed, at)
    return order[src[:m]].astype(np.int32), removed[:m], at[:m]


def within(a: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Which of ``a`` are among ``values`` (ascending, distinct), by bisection."""
    at = np.minimum(np.searchsorted(values, a), max(len(values) - 1, 0))
    return values[at] == a if len(values) else np.zeros(len(a), bool)


def distinct(a: np.ndarray) -> np.ndarray:
    """The distinct values of an integer column; without a sort when it is in order."""
    if len(a) > 1 and (a[1:] >= a[:-1]).all():
        return a[np.concatenate([[True], a[1:] != a[:-1]])]
    return np.unique(a)
