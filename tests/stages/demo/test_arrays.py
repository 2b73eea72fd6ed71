"""The table builder's Arrow helpers build what pyarrow's own constructors would."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from stages.demo.arrays import repeated


def test_repeated():
    r = repeated("id", 5)
    r.validate(full=True)
    assert r.to_pylist() == ["id"] * 5 and len(r.dictionary) == 1


@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 1000])
def test_split_entities_matches_numpy(n):
    """The kernel's columns and the model column's packed validity bitmap against numpy."""
    from stages.demo.arrays import dictionary_column, pooled
    from stages.demo.delta import E, ENTITY_FIELDS
    from stages.demo.protocol import MAX_MODELS
    from stages.demo.tablekernels import split_entities

    rng = np.random.default_rng(n)
    states = rng.integers(-300, 300, (max(n, 1), len(ENTITY_FIELDS))).astype(np.int32)
    states[:, E["modelindex"]] = rng.integers(0, MAX_MODELS + 2, len(states))
    row_state = rng.integers(0, len(states), n + 3).astype(np.int32)
    fresh = rng.random(n + 3) < 0.5
    number = rng.integers(0, 1024, n + 3).astype(np.int64)
    src = rng.integers(0, n + 3, n).astype(np.int32)  # the table's rows: some entity rows, repeated
    slots = np.full(MAX_MODELS, -1, np.int32)
    named = rng.random(MAX_MODELS) < 0.6
    named[0] = False  # no model: never a name
    slots[named] = np.arange(int(named.sum()), dtype=np.int32)
    names = pa.array([f"m{k}" for k in range(int(named.sum()))])
    outs = (pooled(n, np.int16), pooled((4, n), np.int16), pooled((2, n), np.int32),
            pooled((3, n), np.int64), pooled((6, n), np.float32), pooled(n, np.int32),
            pooled((n + 7) // 8, np.uint8))
    missing = split_entities(states, src, row_state, fresh, number, slots, *outs)
    out_number, ints16, ints32, ints64, floats, model, valid = outs
    s = states[row_state[src]].astype(np.int64)
    fresh = fresh[src]
    assert (out_number == number[src]).all()
    assert (ints16[0] == s[:, E["modelindex"]]).all() and (ints16[2] == s[:, E["sound"]]).all()
    assert (ints16[3] == np.where(fresh, s[:, E["event"]], 0)).all()
    assert (ints64[1] == s[:, E["effects"]]).all() and (ints32[1] == s[:, E["solid"]]).all()
    assert np.array_equal(floats[0], s[:, E["origin_x"]].astype(np.float32) * np.float32(0.125))
    index = s[:, E["modelindex"]]
    entry = np.where((index > 0) & (index < MAX_MODELS), slots[np.clip(index, 0, MAX_MODELS - 1)], -1)
    assert missing == int((entry < 0).sum())
    got = dictionary_column(model, valid, missing, names)
    got.validate(full=True)
    assert got.null_count == missing
    want = names.take(pa.array(np.where(entry < 0, 0, entry), mask=entry < 0))
    assert got.cast(pa.string()).equals(want)
    if n & 7:  # the bits past the last row are zero (the same bytes every run)
        assert valid[-1] >> (n & 7) == 0


@pytest.mark.parametrize("a", [[], [5], [3, 3, 3], [1, 2, 3], [1, 1, 2, 2, 2, 7], [3, 1, 2, 1],
                               [0, 1, 0, 1, 70000], [-2, 5, -2], [65535, 0, 65535]])
def test_n_distinct_is_unique_count(a):
    from stages.demo.arrays import n_distinct

    a = np.array(a, np.int64)
    assert n_distinct(a) == len(np.unique(a))


@pytest.mark.parametrize("n", [0, 1, 9, 1000])
def test_split_players_matches_numpy(n):
    """The vitals are the stats' slots, the weapon column null where the gun has no name."""
    from stages.demo.arrays import dictionary_column, pooled
    from stages.demo.delta import P, PLAYER_FIELDS, STATS0
    from stages.demo.protocol import MAX_MODELS, MAX_STATS, STAT_AMMO, STAT_ARMOR, STAT_FRAGS, STAT_HEALTH
    from stages.demo.tablekernels import split_players

    rng = np.random.default_rng(n)
    st = rng.integers(-300, 300, (n, len(PLAYER_FIELDS))).astype(np.int32)
    st[:, P["gunindex"]] = rng.integers(0, MAX_MODELS, n)
    slots = np.where(rng.random(MAX_MODELS) < 0.5, np.arange(MAX_MODELS), -1).astype(np.int32)
    slots[0] = -1
    names = pa.array([f"w{k}" for k in range(MAX_MODELS)])
    ints16, floats, stats = pooled((3, n), np.int16), pooled((9, n), np.float32), pooled((n, MAX_STATS), np.int16)
    vitals, gun, valid = pooled((4, n), np.int16), pooled(n, np.int32), pooled((n + 7) // 8, np.uint8)
    missing = split_players(st, slots, ints16, floats, stats, vitals, gun, valid)
    assert (stats == st[:, STATS0:STATS0 + MAX_STATS]).all()
    for k, slot in enumerate((STAT_HEALTH, STAT_ARMOR, STAT_AMMO, STAT_FRAGS)):
        assert (vitals[k] == st[:, STATS0 + slot]).all()
    entry = slots[st[:, P["gunindex"]]] if n else np.zeros(0, np.int32)
    got = dictionary_column(gun, valid, missing, names)
    got.validate(full=True)
    assert missing == int((entry < 0).sum()) == got.null_count
    assert got.cast(pa.string()).equals(names.take(pa.array(np.where(entry < 0, 0, entry), mask=entry < 0)))
