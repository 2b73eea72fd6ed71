"""navigate: shortest routes around a planted wall, one-way drops, move kinds kept; the bot
routes along them when its target is far, then hands back to the model."""

from __future__ import annotations

import math

import numpy as np
import polars as pl

from stages.client.navigate import Navigator

from test_bot import _bot, _me

# a 5 x 3 grid, 32 qu apart; a wall between x = 32 and x = 64 on rows y = 0 and y = 32
XS, YS = (0, 32, 64, 96, 128), (0, 32, 64)
NODES = np.array([[x, y, 0.0] for y in YS for x in XS])


def _grid_edges(kind_of=lambda a, b: "walk"):
    src, dst = [], []
    for i, (x, y, _) in enumerate(NODES):
        for j, (u, v, _) in enumerate(NODES):
            if abs(x - u) + abs(y - v) == 32 and not ({x, u} == {32, 64} and y == v and y < 64):
                src.append(i)
                dst.append(j)
    length = np.linalg.norm(NODES[dst] - NODES[src], axis=1)
    return np.array(src), np.array(dst), length, [kind_of(a, b) for a, b in zip(src, dst)]


def test_the_route_goes_around_the_wall():
    nav = Navigator(NODES, *_grid_edges())
    r = nav.route([0, 0, 0], [128, 0, 0])
    assert r.length == 32 * 4 + 2 * 64  # up to the gap row, across, back down
    assert [64, 64, 0] in r.points.tolist() and [64, 0, 0] not in r.points.tolist()[:-3]
    assert r.points[0].tolist() == [0, 0, 0] and r.points[-1].tolist() == [128, 0, 0]


def test_drops_are_one_way_and_kinds_are_kept():
    src, dst, length, kind = _grid_edges(lambda a, b: "jump" if (a, b) == (2, 3) else "walk")
    far = np.vstack([NODES, [[0, 0, -200.0]]])
    nav = Navigator(far, np.append(src, 0), np.append(dst, len(NODES)), np.append(length, 200),
                    kind + ["drop"])
    assert nav.route([0, 0, 0], [0, 0, -200]).kinds[-1] == "drop"
    assert nav.route([0, 0, -200], [0, 0, 0]) is None  # nothing climbs back
    assert "jump" not in nav.route([0, 64, 0], [128, 64, 0]).kinds
    tables = (pl.DataFrame({"map": "m", "node": np.arange(len(NODES)), "x": NODES[:, 0],
                            "y": NODES[:, 1], "z": NODES[:, 2]}),
              pl.DataFrame({"map": "m", "src": src, "dst": dst, "length": length, "kind": kind}))
    assert Navigator.from_tables(*tables, "m").route([0, 0, 0], [128, 0, 0]).length == 256
    assert Navigator.from_tables(*tables, "other") is None


def test_a_far_target_is_reached_along_the_route_then_the_model_steers():
    bot, _ = _bot(motion="direct")
    # the line field's waypoints are (0, 0), (100, 0), ...; the bot spawns 400 qu away, behind a
    # wall the route goes around by x = -200
    pts = np.array([[0, -400, 0], [-200, -400, 0], [-200, 0, 0], [100, 0, 0.0]])
    bot.k.nav = Navigator(pts, np.array([0, 1, 2]), np.array([1, 2, 3]),
                          np.array([200.0, 400, 300]), ["walk", "walk", "walk"])
    bot.observe(_me(0, -400, 90.0))
    assert bot.target == 1 and bot.route is not None and bot.log.nav_routes == 1
    cmd = bot.command()
    assert cmd.yaw > 90.0  # turning towards (-200, -400), not at the waypoint (yaw 76)
    for x, y in ((-200, -400), (-200, 0)):
        bot.observe(_me(x, y, 90.0))
        bot.command()
    assert bot.log.nav_frames == 3 and bot.log.model_frames == 0
    bot.observe(_me(100, 0, 0.0))  # the route's end: the waypoint, the model steps on
    bot.command()
    assert bot.route is None and bot.log.model_frames == 1 and bot.target == 2


def test_without_a_graph_or_near_the_target_the_model_steers():
    bot, _ = _bot(motion="direct")
    bot.observe(_me(0, -400, 90.0))
    assert bot.route is None and bot.command() is not None and bot.log.model_frames == 1
    near, _ = _bot(motion="direct")
    near.k.nav = Navigator(NODES, *_grid_edges())
    near.observe(_me(10, 0, 0.0))
    near.command()
    assert near.route is None and near.log.nav_frames == 0
    assert math.isfinite(near.log.off_graph_qu)


def test_a_route_stuck_on_a_node_avoids_it_next_time():
    nav = Navigator(NODES, *_grid_edges())
    # a closed door at (64, 64): the only gap; with it avoided the route still exists, costlier
    door = int(np.flatnonzero((NODES == [64, 64, 0]).all(axis=1))[0])
    r = nav.route([0, 0, 0], [128, 0, 0], avoid=[door])
    assert r.length == 256 and door in r.nodes.tolist()  # no other way: through it, but priced
    bot, _ = _bot(motion="direct", replan_frames=3)
    pts = np.array([[0, -400, 0], [-200, -400, 0], [-200, 0, 0], [100, 0, 0.0],
                    [300, -400, 0], [300, 0, 0]])
    bot.k.nav = Navigator(pts, np.array([0, 1, 2, 0, 4, 5]), np.array([1, 2, 3, 4, 5, 3]),
                          np.array([200.0, 400, 300, 300, 400, 200]), ["walk"] * 6)
    bot.observe(_me(0, -400, 90.0))
    assert bot.route.nodes.tolist() == [0, 1, 2, 3]
    for _ in range(4):  # no progress towards (-200, -400): stuck, re-route around node 1
        bot.command()
        bot.observe(_me(0, -400, 90.0))
    assert bot.avoid == [1] and bot.route.nodes.tolist() == [0, 4, 5, 3]


def test_a_failed_edge_is_priced_out_and_taken_only_when_nothing_else_goes():
    nav = Navigator(NODES, *_grid_edges())
    edges = lambda r: list(zip(r.nodes.tolist(), r.nodes[1:].tolist()))  # noqa: E731
    r = nav.route([0, 64, 0], [128, 64, 0])
    assert r.nodes.tolist() == [10, 11, 12, 13, 14]  # along the top row, through the gap
    r = nav.route([0, 64, 0], [128, 64, 0], avoid_edges=[(12, 13)])
    assert (12, 13) not in edges(r) and (11, 12) in edges(r)
    assert r.length == 4 * 32 + 2 * 32  # down a row and back up round the failed move
    # the wall's only gap is 11 -> 12: a failed move there is taken again, nothing else goes
    r = nav.route([0, 64, 0], [128, 64, 0], avoid_edges=[(11, 12)])
    assert (11, 12) in edges(r)


def test_a_teleport_costs_a_step_and_a_door_its_wait():
    src, dst, length, kind = _grid_edges()
    far = np.vstack([NODES, [[2000.0, 0, 0]], [[2032.0, 0, 0]]])
    # node 0 teleports to node 15 (2000 qu away); 16 is a walk beyond it
    nav = Navigator(far, np.append(src, [0, 15]), np.append(dst, [15, 16]),
                    np.append(length, [2000.0, 32.0]), kind + ["teleport", "walk"])
    assert nav.route([0, 0, 0], [2032, 0, 0]).kinds[1:] == ("teleport", "walk")
    # a door in the only gap (row y = 64, x 32 -> 64): the route goes through it, kind kept
    door = lambda a, b: "door" if {a, b} == {11, 12} else "walk"  # noqa: E731
    nav = Navigator(NODES, *_grid_edges(door))
    r = nav.route([0, 0, 0], [128, 0, 0])
    assert "door" in r.kinds and r.length == 32 * 4 + 2 * 64
