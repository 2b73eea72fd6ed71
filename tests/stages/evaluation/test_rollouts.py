"""Table-1 tasks, spawns and runs on planted corridors whose answers follow by hand."""

from __future__ import annotations

import math

import numpy as np
import polars as pl
import pytest

from stages.evaluation import agents as A
from stages.evaluation import rollouts as R
from stages.evaluation import tasks as T
from stages.learn.bayes_policy import BayesPolicy
from stages.learn.spaces import SituationSpace, StateSpace
from tests.helpers.planted import walk

CORRIDOR = np.c_[np.arange(10) * 100.0, np.zeros(10), np.zeros(10)]


def with_play(df: pl.DataFrame, alive=None) -> pl.DataFrame:
    """Planted frames as a fold's rows: alive flags, and extract-like status columns."""
    n = df.height
    return df.with_columns(alive=pl.Series(alive if alive is not None else [True] * n),
                           health=pl.lit(100, pl.Int16), armor=pl.lit(0, pl.Int16),
                           inventory=pl.lit([], pl.List(pl.String)), has_weapon=pl.lit(False))


def pickups(rows):
    return pl.DataFrame(rows, schema={"demo_id": pl.String, "client": pl.Int16, "frame": pl.Int32,
                                      "item": pl.String}, orient="row")


def test_pickups_become_goals_in_order_and_deaths_never_do():
    # walk 0..9 (3 frames per node); pick up Shotgun entering node 3 (frame 9) and Railgun
    # at node 6 (frame 18); die at node 8: the death is a situation change, never a goal
    t = with_play(walk("d", list(range(10))), alive=[True] * 24 + [False] * 6)
    ev = T.pickup_rows(t, pickups([("d", 0, 9, "Shotgun"), ("d", 0, 18, "Railgun"),
                                   ("d", 0, 27, "Rockets")]))   # frame 27: already dead
    assert ev["item"].to_list() == ["Shotgun", "Railgun"]
    (task,) = T.tasks(t, ev, t, CORRIDOR, max_goals=3)
    assert task.goals == (3, 6) and task.goal_items == ("Shotgun", "Railgun")
    assert task.start_node == 0 and task.human_s == pytest.approx(1.8)   # frames 0 -> 18
    assert task.human_path == tuple(range(7))
    a, b = T.tasks(t, ev, t, CORRIDOR, max_goals=1)
    assert (a.goals, b.goals, b.start_node) == ((3,), (6,), 3)
    assert b.human_s == pytest.approx(0.9)


def test_each_task_starts_in_the_status_of_its_own_first_frame():
    # health falls by one a frame and the Shotgun is held from frame 9 on: the second task
    # starts at the first one's last pickup (frame 9) in that frame's status, not the demo's
    t = with_play(walk("d", list(range(10))))
    t = t.with_columns(health=(100 - pl.col("frame")).cast(pl.Int16),
                       inventory=pl.when(pl.col("frame") >= 9).then(pl.lit(["Shotgun"]))
                       .otherwise(pl.lit([], pl.List(pl.String))))
    ev = T.pickup_rows(t, pickups([("d", 0, 9, "Shotgun"), ("d", 0, 18, "Railgun")]))
    a, b = T.tasks(t, ev, t, CORRIDOR, max_goals=1)
    assert a.start_state == {"health": 100, "armor": 0, "inventory": [], "has_weapon": False}
    assert b.start_state == {"health": 91, "armor": 0, "inventory": ["Shotgun"], "has_weapon": False}
    # a start frame the states table lacks gets a spawned player's status
    (c, _) = T.tasks(t, ev, t.filter(pl.col("frame") != 0), CORRIDOR, max_goals=1)
    assert c.start_state == {"health": 100, "armor": 0, "inventory": [], "has_weapon": False}


def test_a_demo_without_pickups_yields_no_task():
    t = with_play(walk("d", list(range(10))))
    assert T.tasks(t, T.pickup_rows(t, pickups([])), t, CORRIDOR) == []


def test_stacked_pickups_are_one_goal_and_one_at_the_start_is_none():
    t = with_play(walk("d", list(range(10))))
    ev = T.pickup_rows(t, pickups([("d", 0, 1, "Shells"), ("d", 0, 9, "Shotgun"),
                                   ("d", 0, 10, "Shells")]))
    (task,) = T.tasks(t, ev, t, CORRIDOR)
    assert task.goals == (3,) and task.goal_items == ("Shotgun",)


def test_the_matched_entity_position_is_the_goal_where_the_map_is_known():
    t = with_play(walk("d", list(range(10))))
    matched = pl.DataFrame({"demo_id": ["d"], "client": [0], "frame": [9], "x": [590.0],
                            "y": [10.0], "z": [0.0]})
    ev = T.pickup_rows(t, pickups([("d", 0, 9, "Shotgun")]), matched)
    (task,) = T.tasks(t, ev, t, CORRIDOR)
    assert task.goals == (6,)      # the shotgun lies at x = 590, nearest waypoint 6


def test_spawn_points_are_the_four_commonest_respawn_places():
    rng = np.random.default_rng(0)
    spots = np.array([[0, 0, 24], [1000, 0, 24], [0, 1000, 24], [1000, 1000, 24], [3000, 0, 24]])
    uses = [6, 5, 4, 3, 1]                      # the fifth spot is used once: not SP 1-4
    rows, f = [], 0
    for spot, k in zip(spots, uses):
        for _ in range(k):
            p = spot + rng.uniform(-8, 8, 3) * [1, 1, 0]
            for alive in (True, True, False):    # a life: two frames alive, then dead
                rows.append({"demo_id": "d", "client": 0, "frame": f, "x": p[0], "y": p[1],
                             "z": p[2], "alive": alive})
                f += 1
    train = pl.DataFrame(rows)
    sp = T.data_spawns(train, CORRIDOR, 4)
    respawns = T.respawn_positions(train)
    assert len(respawns) == sum(uses) and sp.counts == [6, 5, 4, 3] and sp.source == "respawn"
    for xyz, spot in zip(sp.xyz, spots):
        assert np.linalg.norm(xyz - spot) < 16
        assert np.linalg.norm(respawns - xyz, axis=1).min() < 128   # a real respawn place
    few = T.data_spawns(train.filter(pl.col("x") < 500), CORRIDOR, 4)
    assert len(few.xyz) == 2 and few.notes


def test_map_spawns_rank_by_how_often_players_respawned_there():
    spawns = pl.DataFrame({"classname": ["info_player_deathmatch"] * 3 + ["info_player_start"],
                           "x": [0.0, 500.0, 900.0, 50.0], "y": [0.0] * 4, "z": [0.0] * 4})
    train = pl.DataFrame({"demo_id": ["d"] * 4, "client": [0] * 4, "frame": [0, 1, 2, 3],
                          "x": [900.0, 900.0, 0.0, 0.0], "y": [0.0] * 4, "z": [24.0] * 4,
                          "alive": [True, False, True, True]})
    sp = T.bsp_spawns(spawns, train, CORRIDOR, 4)
    assert sp.source == "bsp" and sp.xyz[:, 0].tolist() == [0.0, 900.0, 500.0]
    assert sp.notes   # only three deathmatch spawns


class Follower:
    """Walks the corridor forwards, recording the situations it was given."""

    flagged = 0

    def __init__(self):
        self.seen = []

    def step(self, node, situation, goal, status):
        self.seen.append(situation)
        return min(node + 1, 9)


def corridor_clock():
    speeds, overall = R.edge_speeds(with_play(walk("d", list(range(10)))))
    return R.Clock(CORRIDOR, speeds, overall)


def situations():
    space = SituationSpace(100.0).fit(pl.DataFrame({"inventory": [["Shotgun"]]}))
    return R.Situations(space, np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 1.0]]))  # 1 = holds it


def test_a_run_in_path_time_that_picks_up_what_it_passes():
    spots = {3: [T.Spot("Shotgun", 3, (300.0, 0.0, 0.0))]}
    agent = Follower()
    status = {"health": 100, "armor": 0, "inventory": [], "has_weapon": False}
    run = R.run_task(agent, 0, (6,), status, spots, situations(), corridor_clock())
    assert run.solved and run.time_s == pytest.approx(0.6)   # six 100-qu moves at 1000 qu/s
    assert run.picked == ["Shotgun"] and run.path == list(range(7))
    # the field it follows changes when it takes the shotgun at node 3, not before
    assert agent.seen == [0, 0, 0, 1, 1, 1]


def test_a_run_tells_its_agent_the_clock_and_the_last_pickups_time():
    """bc's seconds since the last pickup read the run's clock (0.1 s per 100-qu move here),
    not the agent's own step count (review2 #7)."""
    seen = []

    class Clocked(Follower):
        def step(self, node, situation, goal, status):
            seen.append((status["t"], status.get("pickup_t")))
            return min(node + 1, 9)

    spots = {3: [T.Spot("Shotgun", 3, (300.0, 0.0, 0.0))]}
    status = {"health": 100, "armor": 0, "inventory": [], "has_weapon": False}
    R.run_task(Clocked(), 0, (6,), status, spots, situations(), corridor_clock())
    t = [x for x, _ in seen]
    assert t == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    assert [p for _, p in seen] == [None, None, None, pytest.approx(0.3), pytest.approx(0.3),
                                    pytest.approx(0.3)]
    assert "t" not in status  # the caller's status is not written to


def test_goals_must_be_reached_in_order_and_in_time():
    status = {"health": 100, "armor": 0, "inventory": [], "has_weapon": False}
    run = R.run_task(Follower(), 5, (3, 6), status, {}, situations(), corridor_clock())
    assert not run.solved and run.goals_reached == 0 and math.isnan(run.time_s)

    class Still(Follower):
        def step(self, node, situation, goal, status):
            return node

    stuck = R.run_task(Still(), 0, (6,), status, {}, situations(), corridor_clock())
    assert not stuck.solved and len(stuck.path) == int(R.LIMIT_S / R.FRAME_TIME_S) + 1


def test_pickups_change_armor_health_and_items_within_their_caps():
    s = {"health": 90, "armor": 45, "inventory": [], "has_weapon": False}
    assert R.picked_up(s, "Jacket Armor", "Railgun")["armor"] == 50          # cap 50
    assert R.picked_up(s, "Body Armor", "Railgun")["armor"] == 145
    assert R.picked_up(s, "Health", "Railgun")["health"] == 100
    r = R.picked_up(s, "Railgun", "Railgun")
    assert r["inventory"] == ["Railgun"] and r["has_weapon"] and s["inventory"] == []


def corridor_graph():
    src = np.r_[np.arange(9), np.arange(1, 10)]
    dst = np.r_[np.arange(1, 10), np.arange(9)]
    return A.Graph(src, dst, np.full(len(src), 100.0), CORRIDOR)


def test_shortest_path_and_random_walk_stay_on_the_graph():
    g = corridor_graph()
    sp = A.ShortestPath(g)
    path, node = [], 0
    while node != 9:
        node = sp.step(node, 0, 9, {})
        path.append(node)
    assert path == list(range(1, 10))
    rw = A.RandomWalk(g, np.random.default_rng(0))
    node = 4
    for _ in range(50):
        nxt = rw.step(node, 0, 9, {})
        assert abs(nxt - node) == 1
        node = nxt


def corridor_policy(prior_forward: float):
    """States 0..9 along the corridor, subgoal the next state; primitive 0 runs forward
    (+x at 300 qu/s), primitive 1 backwards; ``prior_forward`` = P(primitive 0 | state)."""
    ns = 10
    tr = pl.DataFrame({"state": range(ns - 1), "next_state": range(1, ns), "count": [1] * 9,
                       "prob": [1.0] * 9})
    fw = pl.concat([tr.with_columns(primitive=pl.lit(a)) for a in (0, 1)]).select(
        "state", "primitive", "next_state", "count", "prob")
    pas = pl.DataFrame({"state": np.repeat(range(ns), 2), "primitive": [0, 1] * ns, "count": 1,
                        "prob": [prior_forward, 1 - prior_forward] * ns})
    pap = pl.DataFrame({"prev_primitive": [0, 0, 1, 1], "primitive": [0, 1, 0, 1],
                        "prob": [0.5] * 4})
    pa_ = pl.DataFrame({"primitive": [0, 1], "prob": [0.5, 0.5]})
    states = pl.DataFrame({"map": ["m"] * ns, "state": range(ns), "x": CORRIDOR[:, 0],
                           "y": [0.0] * ns, "z": [0.0] * ns, "has_weapon": [0.0] * ns,
                           "armor": [0.0] * ns})
    return BayesPolicy.from_tables(tr, fw, pas, pap, pa_, states, selection="map", seed=0)


def test_the_bayes_agent_executes_eq4_and_follows_a_planted_corridor():
    prims = np.array([[0.0, 0.0, 300.0, 0.0, 0.0], [0.0, 0.0, -300.0, 0.0, 0.0]])
    st = pl.DataFrame({"x": CORRIDOR[:, 0], "y": [0.0] * 10, "z": [0.0] * 10,
                       "has_weapon": [False] * 10, "armor": [0] * 10})
    space = StateSpace().fit(st)
    centers = space.transform(st)
    status = {"health": 100, "armor": 0, "inventory": [], "has_weapon": False}

    def run(prior_forward):
        agent = A.BayesAgent(corridor_policy(prior_forward), prims, space, centers, corridor_graph(),
                             np.random.default_rng(0), CORRIDOR[0], reach=150.0)
        return R.run_task(agent, 0, (9,), status, {}, situations(), corridor_clock(), 30.0)

    forward = run(0.9)      # eq. 4 picks the forward primitive: its motion walks the corridor
    assert forward.solved
    assert T.collapse(forward.path).tolist() == list(range(10))
    backward = run(0.1)     # the planted primitive runs backwards: the agent never gets there
    assert not backward.solved and max(backward.path) <= 1
