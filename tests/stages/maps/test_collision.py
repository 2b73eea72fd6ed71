"""collision: box traces on a planted brush (expected values by hand), fuzzed against the
slow reference on the shared maps, corrupted maps refused or traced without a crash, and
no position of the shared demos inside a brush."""

from __future__ import annotations

import numpy as np
import pytest

from stages.maps.bsp import open_bsp
from stages.maps.collision import (DIST_EPSILON, PLAYER_MAXS, PLAYER_MINS, Hull, box_trace,
                                   load_hull, point_leaf, with_boxes,
                                   without_boxes)
from stages.maps.errors import MapError
from stages.maps.formats import MASK_PLAYERSOLID, MASK_SOLID, Contents, Lump

from collisionreference import RefTrace

FUZZ_MAPS = ("terminal", "city", "urbanjungle")


def one_box(lo, hi, contents=int(Contents.SOLID)) -> Hull:
    """A map of one axis-aligned brush: a root split far away, both sides the leaf holding it."""
    normals = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1],
                        [1, 0, 0]], np.float64)
    dists = np.array([hi[0], -lo[0], hi[1], -lo[1], hi[2], -lo[2], 5000.0])
    i = lambda *v: np.array(v, np.int32)  # noqa: E731
    return Hull(normals, dists, i(0, 0, 1, 1, 2, 2, 0), i(6), np.array([[-2, -2]], np.int32),
                i(int(Contents.SOLID), contents), i(-1, 0), i(0, 0), i(0, 0), i(0, 1), i(0),
                i(0), i(6), i(contents), i(0, 1, 2, 3, 4, 5), 0)


WALL = one_box((0, -100, -100), (64, 100, 100))


def test_a_box_stops_its_extent_and_an_epsilon_short_of_a_wall():
    t = box_trace(WALL, [-100, 0, 0], [100, 0, 0])
    # the -x side pushed out by maxs.x = 16: contact at x = -16, backed off by 1/32
    assert t.endpos[0, 0] == pytest.approx(-16 - DIST_EPSILON, abs=1e-9)
    assert t.fraction[0] == pytest.approx((84 - DIST_EPSILON) / 200)
    assert t.normal[0].tolist() == [-1, 0, 0] and not t.startsolid[0] and t.contents[0] == 1
    point = box_trace(WALL, [-100, 0, 0], [100, 0, 0], mins=np.zeros(3), maxs=np.zeros(3))
    assert point.endpos[0, 0] == pytest.approx(-DIST_EPSILON, abs=1e-9)
    down = box_trace(WALL, [32, 0, 200], [32, 0, 0])  # onto the top: mins.z = -24
    assert down.endpos[0, 2] == pytest.approx(124 + DIST_EPSILON) and down.normal[0, 2] == 1


def test_start_and_all_solid_and_the_position_test():
    out = box_trace(WALL, [10, 0, 0], [-200, 0, 0])
    assert out.startsolid[0] and not out.allsolid[0]
    inside = box_trace(WALL, [[10, 0, 0], [-17, 0, 0], [-15, 0, 0]],
                       [[10, 0, 0], [-17, 0, 0], [-15, 0, 0]])
    assert inside.allsolid.tolist() == [True, False, True]
    assert inside.fraction.tolist() == [0, 1, 0]
    missed = box_trace(WALL, [-100, 200, 0], [100, 200, 0])
    assert missed.fraction[0] == 1 and missed.endpos[0].tolist() == [100, 200, 0]


def test_the_mask_decides_what_blocks():
    water = one_box((0, -100, -100), (64, 100, 100), int(Contents.WATER))
    assert box_trace(water, [-100, 0, 0], [100, 0, 0]).fraction[0] == 1
    clip = one_box((0, -100, -100), (64, 100, 100), int(Contents.PLAYERCLIP))
    assert box_trace(clip, [-100, 0, 0], [100, 0, 0]).fraction[0] < 1
    assert box_trace(clip, [-100, 0, 0], [100, 0, 0], mask=int(Contents.SOLID)).fraction[0] == 1


def test_a_solid_box_clips_exactly_as_the_same_box_brush():
    """A SOLID_BBOX box and a six-sided brush go through the one slab loop
    (``tracekernels.clip_sides``): fuzzed sweeps, position tests and point traces against
    both give the same bits."""
    lo, hi = np.array([-40.0, -24.0, -8.0]), np.array([56.0, 72.0, 40.0])
    brush = one_box(lo, hi, int(Contents.MONSTER))  # a box brush's contents (CM_InitBoxHull)
    boxed = with_boxes(one_box((3000, 3000, 3000), (3001, 3001, 3001)), [lo], [hi])
    rng = np.random.default_rng(7)
    starts = rng.uniform(-120, 120, (600, 3))
    ends = starts + rng.normal(0, 120, starts.shape)
    ends[:60] = starts[:60]  # position tests
    for mins, maxs in ((PLAYER_MINS, PLAYER_MAXS), (np.zeros(3), np.zeros(3))):
        a = box_trace(brush, starts, ends, mins, maxs)
        b = box_trace(boxed, starts, ends, mins, maxs)
        for got, want in ((b.fraction, a.fraction), (b.normal, a.normal), (b.endpos, a.endpos),
                          (b.startsolid, a.startsolid), (b.allsolid, a.allsolid),
                          (b.contents, a.contents)):
            np.testing.assert_array_equal(got, want)
        assert (a.fraction < 1).sum() >= 30 and (a.fraction == 1).sum() >= 30 and a.startsolid.any()


@pytest.fixture(scope="module")
def hulls(maps_dir):
    return {m: load_hull(open_bsp((maps_dir / f"{m}.bsp").read_bytes(), m)) for m in FUZZ_MAPS}


def _random_traces(hull, rng, n):
    """Starts in the playable space (leafs with a cluster), ends up to 400 qu away, some
    position tests and point traces among them."""
    pts = rng.uniform(hull.mins, hull.maxs, (40 * n, 3))
    pts = pts[hull.leaf_cluster[point_leaf(hull, pts)] >= 0][:n]
    ends = pts + rng.normal(0, 200, pts.shape)
    ends[: n // 10] = pts[: n // 10]  # position tests
    return pts, ends


def test_with_boxes_replaces_the_boxes_and_without_boxes_drops_them():
    """The nav tables trace spawns' floors with the pads dropped (``without_boxes``); a second
    ``with_boxes`` replaces the first's boxes, it does not add to them."""
    far = one_box((3000, 3000, 3000), (3001, 3001, 3001))
    a = with_boxes(far, [[0, -64, -64]], [[32, 64, 64]])
    b = with_boxes(a, [[200, -64, -64]], [[232, 64, 64]])
    start, end = np.array([[-100.0, 0, 0]]), np.array([[400.0, 0, 0]])
    hit = lambda h: box_trace(h, start, end).endpos[0, 0]  # noqa: E731
    assert hit(a) == pytest.approx(-16 - DIST_EPSILON)  # the first box, less the player's 16
    assert hit(b) == pytest.approx(184 - DIST_EPSILON)  # only the second box is left
    assert hit(without_boxes(b)) == 400.0 and len(without_boxes(b).box_lo) == 0


def test_a_solid_box_blocks_only_a_mask_with_monster_contents():
    """The engine's box brush is CONTENTS_MONSTER: a player's trace (MASK_PLAYERSOLID) stops
    on it, an item's drop (MASK_SOLID) or a CONTENTS_SOLID-only trace passes through."""
    boxed = with_boxes(one_box((3000, 3000, 3000), (3001, 3001, 3001)),
                       [[-32, -32, -24]], [[32, 32, -16]])  # a spawn pad about the origin
    start, end, at = np.array([[0.0, 0, 100]]), np.array([[0.0, 0, -100]]), np.array([[0.0, 0, 0]])
    t = box_trace(boxed, start, end)
    assert t.endpos[0, 2] == pytest.approx(-16 + 24 + DIST_EPSILON)
    assert t.contents[0] == int(Contents.MONSTER)
    assert box_trace(boxed, at, at).startsolid[0]
    for mask in (int(MASK_SOLID), int(Contents.SOLID)):
        assert box_trace(boxed, start, end, mask=mask).fraction[0] == 1.0
        assert not box_trace(boxed, at, at, mask=mask).startsolid[0]


@pytest.mark.maps
@pytest.mark.parametrize("name", FUZZ_MAPS)
def test_fuzzed_traces_agree_with_the_slow_reference(hulls, name):
    hull, rng = hulls[name], np.random.default_rng(31)
    starts, ends = _random_traces(hull, rng, 300)
    for mins, maxs in (((-16, -16, -24), (16, 16, 32)), ((0, 0, 0), (0, 0, 0)),
                       ((-15, -15, -15), (15, 15, 15))):
        got = box_trace(hull, starts, ends, mins, maxs)
        for i in range(len(starts)):
            ref = RefTrace(hull, starts[i], ends[i], mins, maxs, int(MASK_PLAYERSOLID))
            assert got.fraction[i] == pytest.approx(ref.fraction, abs=1e-9), i
            assert (got.startsolid[i], got.allsolid[i]) == (ref.startsolid, ref.allsolid), i
            np.testing.assert_allclose(got.endpos[i], ref.endpos, atol=1e-6)
            if ref.fraction < 1:
                np.testing.assert_allclose(got.normal[i], ref.normal, atol=1e-7)
        hit = got.fraction < 1
        assert 0.05 < hit.mean() < 0.95  # the sample both hits and misses walls


@pytest.mark.maps
def test_corrupted_maps_are_refused_or_traced_without_a_crash(maps_dir):
    data = (maps_dir / "icity.bsp").read_bytes()
    bsp = open_bsp(data, "icity")
    rng = np.random.default_rng(7)
    refused = traced = 0
    for _ in range(40):
        bad = bytearray(data)
        lump = rng.choice([Lump.PLANES, Lump.NODES, Lump.LEAFS, Lump.LEAFBRUSHES, Lump.BRUSHES,
                           Lump.BRUSHSIDES])
        ofs, length = bsp.lumps[lump]
        at = ofs + rng.integers(0, length, 16)
        bad[at[0]:at[0] + 1] = b"\xff"
        for a in at[1:]:
            bad[a] = int(rng.integers(0, 256))
        try:
            hull = load_hull(open_bsp(bytes(bad), "bad"))
        except MapError as exc:
            assert exc.offset >= 0
            refused += 1
            continue
        starts, ends = _random_traces(hull, rng, 50) if (hull.leaf_cluster >= 0).any() else (
            rng.uniform(-2000, 2000, (50, 3)), rng.uniform(-2000, 2000, (50, 3)))
        t = box_trace(hull, starts, ends)
        assert ((t.fraction >= 0) & (t.fraction <= 1) | np.isnan(t.fraction)).all()
        traced += 1
    assert refused and traced


@pytest.mark.maps
def test_a_damaged_plane_type_is_a_general_plane_never_an_axis_index(maps_dir, hulls):
    # an axial plane's type (0-2) is the axis the kernels index unchecked; a type byte
    # damaged negative (here every 7th plane's) crashed the process. Read as a general
    # plane, whose normal says the same, every trace is as on the undamaged map
    data = bytearray((maps_dir / "city.bsp").read_bytes())
    ofs, length = open_bsp(bytes(data), "city").lumps[Lump.PLANES]
    for i in range(0, length // 20, 7):
        data[ofs + 20 * i + 16:ofs + 20 * i + 20] = (-(1 << 30)).to_bytes(4, "little", signed=True)
    damaged = load_hull(open_bsp(bytes(data), "city"))
    assert set(np.unique(damaged.plane_type)) <= {0, 1, 2, 3}
    rng = np.random.default_rng(3)
    starts, ends = _random_traces(hulls["city"], rng, 300)
    a, b = box_trace(hulls["city"], starts, ends), box_trace(damaged, starts, ends)
    assert np.allclose(a.fraction, b.fraction, atol=1e-9)
    assert (a.startsolid == b.startsolid).all()


@pytest.mark.maps
@pytest.mark.corpus
def test_no_position_in_a_shared_demo_starts_solid(hulls, corpus_dir):
    from stages.demo.reader import read_demo

    checked = 0
    for demo in sorted(corpus_dir.glob("*.dm2")):
        t = read_demo(demo)
        name = t["demos"]["map"][0].as_py()
        if name not in hulls:
            continue
        f = t["frames"]
        alive = np.asarray(f["valid"].to_numpy(zero_copy_only=False), bool)
        xyz = np.stack([f[c].to_numpy(zero_copy_only=False) for c in ("origin_x", "origin_y",
                                                                       "origin_z")], 1)
        xyz = xyz[alive & np.isfinite(xyz).all(axis=1)]
        tr = box_trace(hulls[name], xyz, xyz)
        assert not tr.startsolid.any(), (demo.name, xyz[tr.startsolid][:5])
        checked += len(xyz)
    assert checked > 5000
