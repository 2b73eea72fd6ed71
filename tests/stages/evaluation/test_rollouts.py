"""Table-1 rollouts on a planted corridor whose times follow by hand."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from stages.evaluation import rollouts as R
from tests.stages.test_evaluate_planted import walk

SITS = [0, 0, 0, 1, 1, 1, 2, 2, 2, 2]  # pickups on entering node 3 and node 6


def corridor_clock(train):
    speeds, overall = R.edge_speeds(train)
    pos = np.c_[np.arange(10) * 100.0, np.zeros(10), np.zeros(10)]
    return R.Clock(pos, speeds, overall)


def test_tasks_are_pickup_sequences_with_human_time():
    t = walk("d", list(range(10)), situations=SITS)
    (task,) = R.tasks(t, max_goals=3)
    assert task.goals == (3, 6) and task.situations == (0, 1)
    assert task.start_node == 0
    assert task.human_s == pytest.approx(1.8)  # frame 18 (enter node 6) - frame 0, 10 Hz
    a, b = R.tasks(t, max_goals=1)
    assert (a.goals, b.goals, b.start_node, b.situations) == ((3,), (6,), 3, (1,))
    assert b.human_s == pytest.approx(0.9)


def test_edge_speeds_are_the_humans_median():
    speeds, overall = R.edge_speeds(walk("d", list(range(10))))
    # 100 qu per node change in one 0.1 s frame; dwelling frames are not moves
    assert speeds.height == 9 and np.allclose(speeds["speed"].to_numpy(), 1000.0)
    assert overall == pytest.approx(1000.0)


def test_a_corridor_follower_solves_in_path_time():
    train = walk("d", list(range(10)), situations=SITS)
    (task,) = R.tasks(train)
    clock = corridor_clock(train)
    run = R.run_task(lambda node, sit: min(node + 1, 9), 0, task, clock)
    assert run.solved and run.goals_reached == 2
    assert run.time_s == pytest.approx(0.6)      # six 100-qu moves at 1000 qu/s
    assert run.path == list(range(7))            # stops at the last goal
    assert run.time_s / task.human_s == pytest.approx(1 / 3)


def test_goals_must_be_reached_in_order_and_in_time():
    train = walk("d", list(range(10)), situations=SITS)
    (task,) = R.tasks(train)
    clock = corridor_clock(train)
    # starting past the first goal: node 6 is visited, but goal 3 never comes
    run = R.run_task(lambda node, sit: min(node + 1, 9), 5, task, clock)
    assert not run.solved and run.goals_reached == 0 and np.isnan(run.time_s)
    # standing still times out after 120 s of frames
    stuck = R.run_task(lambda node, sit: node, 0, task, clock)
    assert not stuck.solved and len(stuck.path) == int(R.LIMIT_S / R.FRAME_S) + 1


def test_the_agent_sees_the_situation_of_the_next_goal():
    train = walk("d", list(range(10)), situations=SITS)
    (task,) = R.tasks(train)
    seen = []
    R.run_task(lambda node, sit: seen.append((node, sit)) or node + 1, 0, task,
               corridor_clock(train))
    assert seen == [(0, 0), (1, 0), (2, 0), (3, 1), (4, 1), (5, 1)]


def test_spawn_nodes_are_the_commonest_trajectory_starts():
    a = pl.concat([walk("d", [2, 3], segment=0), walk("d", [2, 4], segment=1, start_frame=50),
                   walk("d", [7, 3], segment=2, start_frame=90)])
    assert R.spawn_nodes(a, n=4) == [2, 7]


def test_random_walk_is_seeded_and_stays_on_edges():
    src, dst = np.array([0, 0, 1, 2]), np.array([1, 2, 0, 0])
    a = R.random_walk_step(src, dst, np.random.default_rng(1))
    b = R.random_walk_step(src, dst, np.random.default_rng(1))
    pa = [0]
    pb = [0]
    for _ in range(50):
        pa.append(a(pa[-1], 0))
        pb.append(b(pb[-1], 0))
    assert pa == pb
    edges = set(zip(src.tolist(), dst.tolist()))
    assert all((u, v) in edges for u, v in zip(pa, pa[1:]))
    assert R.random_walk_step(src, dst, np.random.default_rng(0))(5, 0) == 5  # no edge: stay


def test_visit_counts_collapse_repeats():
    np.testing.assert_array_equal(R.visit_counts([[0, 0, 1, 0], [2]], 3), [2, 1, 1])
    h = R.human_visits(walk("d", [0, 1, 0], dwell=4), 3)
    np.testing.assert_array_equal(h, [2, 1, 0])


def test_tasks_carry_the_human_path():
    t = walk("d", list(range(10)), situations=SITS)
    a, b = R.tasks(t, max_goals=1)
    assert a.human_path == (0, 1, 2, 3) and b.human_path == (3, 4, 5, 6)


def test_only_gains_are_pickups():
    sits = pl.DataFrame({"situation": [0, 1, 2], "health": [100.0, 100.0, 40.0],
                         "armor": [0.0, 50.0, 50.0],
                         "inventory": [[], ["Railgun"], ["Railgun"]]})
    pairs = set(R.pickup_pairs(sits).iter_rows())
    # 0 -> 1 and 0 -> 2 gain armor and a railgun, 2 -> 1 and 2 -> 0 gain health;
    # 1 -> 2 is damage and 1 -> 0 loses armor and the railgun: no pickups
    assert pairs == {(0, 1), (0, 2), (2, 1), (2, 0)}
    t = walk("d", list(range(10)), situations=[0, 0, 0, 1, 1, 1, 2, 2, 2, 2])
    (task,) = R.tasks(t, pickups=R.pickup_pairs(sits))
    assert task.goals == (3,)                       # the 1 -> 2 change (damage) is no goal


def test_pickups_at_one_waypoint_are_one_goal():
    # two pickups on node 3 (situation 0 -> 1, then 1 -> 2 while still there), one on node 6
    sits = [0, 0, 0, 1, 2, 2, 3, 3, 3, 3]
    t = walk("d", [0, 1, 2, 3, 3, 4, 6, 7, 8, 9], situations=sits)
    chunks = R.tasks(t, max_goals=1)
    assert [x.goals for x in chunks] == [(3,), (6,)]
    (task,) = R.tasks(t)
    assert task.goals == (3, 6) and task.situations == (0, 2)


def test_a_pickup_at_the_start_waypoint_is_no_goal():
    # the player picks something up on its first node, then walks to node 3 for another
    t = walk("d", [0, 0, 1, 2, 3], situations=[0, 1, 1, 1, 2])
    (task,) = R.tasks(t)
    assert task.goals == (3,) and task.situations == (1,) and task.start_node == 0
    # a trajectory whose only pickup is where it starts has no task at all
    assert R.tasks(walk("d", [0, 0, 1], situations=[0, 1, 1])) == []
