"""The paper protocol (2004's Table 1) on planted demonstrations whose answers are known."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from stages.evaluation.agents import FieldAgent, Graph
from stages.evaluation.paper import TaskPhases, on_spots, paper_tasks, task_patterns
from stages.evaluation.rollouts import Clock, run_task
from stages.evaluation.tasks import Spot, Task, _phases
from stages.learn.potential_field import FieldParams, PotentialField

FRESH = {"health": 100, "armor": 0, "inventory": [], "has_weapon": False}


def demo(i: int, goals, items, phases, human_s=10.0) -> Task:
    return Task(i, f"d{i}", 0, 0, phases[0][0], (0.0, 0.0, 0.0), dict(FRESH), tuple(goals),
                tuple(items), human_s, tuple(w for p in phases for w in p), tuple(map(tuple, phases)))


def test_phases_end_on_each_goal_and_start_where_the_last_ended():
    frames = np.arange(10)
    walked = np.array([5, 5, 6, 7, 7, 8, 9, 9, 3, 4])
    # the first pickup at frame 4 is taken from node 7, one short of its item's node 70
    assert _phases(frames, walked, [4, 9], [70, 4]) == ((5, 6, 7, 70), (70, 8, 9, 3, 4))


def test_a_repeated_task_holds_its_last_demonstration_out_and_a_single_one_is_in_sample():
    a = demo(0, [3, 7], ["Railgun", "Body Armor"], [[1, 2, 3], [3, 5, 7]])
    b = demo(1, [3, 7], ["Railgun", "Body Armor"], [[0, 3], [3, 6, 7]])
    c = demo(2, [4], ["Shells"], [[1, 4]])
    tasks = paper_tasks([a, c, b])
    assert [t.goals for t in tasks] == [(3, 7), (4,)]
    assert tasks[0].held_out is b and tasks[0].train == (a,) and not tasks[0].in_sample
    assert tasks[1].held_out is c and tasks[1].train == (c,) and tasks[1].in_sample
    # announced tasks group by their items: the waypoints where they were taken vary
    d = demo(3, [2, 7], ["Railgun", "Body Armor"], [[1, 2], [2, 7]])
    assert [len(t.train) for t in paper_tasks([a, b, d], by_items=True)] == [2]


def test_goals_move_to_the_item_spot_they_were_taken_from():
    xyz = np.array([[0, 0, 0], [100, 0, 0], [200, 0, 0], [300, 0, 0]], float)
    spots = [Spot("Railgun", 3, (300.0, 0.0, 0.0)), Spot("Shells", 1, (100.0, 0.0, 0.0))]
    d = on_spots(demo(0, [2], ["Railgun"], [[0, 1, 2]]), spots, xyz)  # taken one node short
    assert d.goals == (3,) and d.phases == ((0, 1, 3),)


def test_a_task_bots_situation_is_the_count_of_its_items_taken_in_order():
    phases = TaskPhases(("Shells", "Railgun"))
    assert phases.of(FRESH) == 0
    assert phases.of({**FRESH, "taken": ["Railgun", "Health"]}) == 0   # out of order: no progress
    assert phases.of({**FRESH, "taken": ["Health", "Shells", "Cells", "Railgun"]}) == 2


def test_each_demonstration_gives_one_pattern_per_phase_in_that_phase():
    t = paper_tasks([demo(0, [3, 7], ["Shells", "Railgun"], [[1, 2, 3], [3, 5, 7]]),
                     demo(1, [3, 7], ["Shells", "Railgun"], [[0, 3], [3, 6, 7]]),
                     demo(2, [3, 7], ["Shells", "Railgun"], [[4, 3], [3, 7]])])[0]
    p = task_patterns(t, "m")
    got = {k: (g["situation"][0], g.sort("step")["waypoint"].to_list())
           for (k,), g in p.group_by(["pattern"])}
    assert got == {0: (0, [1, 2, 3]), 1: (1, [3, 5, 7]), 2: (0, [0, 3]), 3: (1, [3, 6, 7])}


# A 7 x 7 grid of rooms 100 qu apart, every link walked both ways. The task: the Shotgun in
# the far corner (6, 6), then the Railgun in the corner (0, 6). Three demonstrations, from
# (0, 0), (6, 0) and (3, 0), the last held out; the bot starts from four spawns, two never
# demonstrated, one of them beside the Railgun.
N = 7


def node(c: int, r: int) -> int:
    return r * N + c


def grid():
    xyz = np.array([[100.0 * (i % N), 100.0 * (i // N), 0.0] for i in range(N * N)])
    links = [(node(c, r), node(c + 1, r)) for r in range(N) for c in range(N - 1)]
    links += [(node(c, r), node(c, r + 1)) for r in range(N - 1) for c in range(N)]
    src = [a for a, b in links] + [b for a, b in links]
    dst = [b for a, b in links] + [a for a, b in links]
    edges = pl.DataFrame({"map": "m", "src": src, "dst": dst, "length": 100.0})
    nodes = pl.DataFrame({"map": "m", "waypoint": np.arange(N * N), "x": xyz[:, 0],
                          "y": xyz[:, 1], "z": xyz[:, 2]})
    return edges, nodes, xyz


def line(a: tuple[int, int], b: tuple[int, int]) -> list[int]:
    """Grid nodes from a to b, along x first, then y."""
    (c0, r0), (c1, r1) = a, b
    cs = list(range(c0, c1 + (1 if c1 >= c0 else -1), 1 if c1 >= c0 else -1))
    rs = list(range(r0, r1 + (1 if r1 >= r0 else -1), 1 if r1 >= r0 else -1))
    return [node(c, r0) for c in cs] + [node(c1, r) for r in rs[1:]]


SHOTGUN, RAILGUN = node(6, 6), node(0, 6)
SPOTS = {SHOTGUN: [Spot("Shotgun", SHOTGUN, (600.0, 600.0, 0.0))],
         RAILGUN: [Spot("Railgun", RAILGUN, (0.0, 600.0, 0.0))]}
DEMOS = [demo(0, [SHOTGUN, RAILGUN], ["Shotgun", "Railgun"],
              [line((0, 0), (6, 6)), line((6, 6), (0, 6))]),
         demo(1, [SHOTGUN, RAILGUN], ["Shotgun", "Railgun"],
              [line((6, 0), (6, 6)), line((6, 6), (0, 6))]),
         demo(2, [SHOTGUN, RAILGUN], ["Shotgun", "Railgun"],
              [line((3, 0), (6, 6)), line((6, 6), (0, 6))])]
SPAWNS = [node(0, 0), node(6, 0), node(0, 3), node(1, 5)]


def runs(patterns: pl.DataFrame, situations, limit_s: float = 60.0) -> list:
    edges, nodes, xyz = grid()
    field = PotentialField(FieldParams(desired="max")).fit(edges, nodes, patterns)
    clock = Clock(xyz, pl.DataFrame({"src": [], "dst": [], "speed": []}), 100.0)  # 1 s a move
    return [run_task(FieldAgent(field, np.random.default_rng(i)), s, (SHOTGUN, RAILGUN),
                     dict(FRESH), SPOTS, situations, clock, limit_s)
            for i, s in enumerate(SPAWNS)]


def test_a_planted_two_item_task_is_solved_from_four_spawns():
    task = paper_tasks(DEMOS)[0]
    assert task.train == tuple(DEMOS[:2]) and task.held_out is DEMOS[2]
    done = runs(task_patterns(task, "m"), TaskPhases(task.goal_items))
    assert all(r.solved for r in done)
    assert all(r.picked[:2] == ["Shotgun", "Railgun"] for r in done)
    # 12 moves from (0, 0) to the Shotgun, 6 on to the Railgun: no detour of more than 2x
    assert all(r.time_s <= 2 * 18 for r in done)


def test_the_two_item_task_needs_the_switch_of_situation_at_its_first_pickup():
    # keyed by a situation that no pickup changes (as the prototypes keep shells or a shard),
    # both goals attract at once: the Railgun, nearer from the west, is taken out of order
    task = paper_tasks(DEMOS)[0]
    switched = runs(task_patterns(task, "m"), TaskPhases(task.goal_items))
    one = task_patterns(task, "m").with_columns(situation=pl.lit(0, pl.Int32))

    class Unchanged:
        def of(self, status):
            return 0

    done = runs(one, Unchanged())
    assert all(r.picked[0] == "Shotgun" for r in switched)
    assert sum(r.picked[0] == "Railgun" for r in done) >= 2
    assert sum(r.time_s if r.solved else 60.0 for r in done) > sum(r.time_s for r in switched)


@pytest.mark.parametrize("how, solved", [("max", True), ("sum", False)])
def test_demonstrations_that_part_on_the_way_need_potentials_counted_back_from_the_goal(how, solved):
    # two demonstrations share the corridor 0-1-2 and part at 2, one via 3-4, one via 5-6, to
    # the goal 7; the paper's sum halves after the fork, so 2 is a peak the bot cannot leave
    xy = {0: (0, 0), 1: (100, 0), 2: (200, 0), 3: (300, 100), 4: (400, 100), 5: (300, -100),
          6: (400, -100), 7: (500, 0), 8: (200, 100)}
    links = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 7), (2, 5), (5, 6), (6, 7), (2, 8)]
    src = [a for a, b in links] + [b for a, b in links]
    dst = [b for a, b in links] + [a for a, b in links]
    edges = pl.DataFrame({"map": "m", "src": src, "dst": dst, "length": 100.0})
    nodes = pl.DataFrame({"map": "m", "waypoint": list(xy), "x": [float(v[0]) for v in xy.values()],
                          "y": [float(v[1]) for v in xy.values()], "z": 0.0})
    pats = pl.DataFrame({"map": "m", "pattern": [0] * 6 + [1] * 6, "situation": 0,
                         "step": [*range(6), *range(6)],
                         "waypoint": [0, 1, 2, 3, 4, 7, 0, 1, 2, 5, 6, 7]})
    field = PotentialField(FieldParams(desired=how, deposit=0.0)).fit(edges, nodes, pats)
    ok, _path = field.run_to_goal(0, 0, 7, 30)
    assert ok == solved


def test_a_goal_taken_from_beside_its_spot_is_walked_onto_along_the_graph():
    # a corridor 0-...-9, and the Railgun's spot 11 beyond a side room 10 off 9: the
    # demonstrators took the Railgun from 9, reaching for it. Put straight after 8 (where
    # they stood gives way to the spot), the spot is no step the bot can take: the pattern's
    # last step is no edge, and its field peaks at 8, one room short of the goal. The field
    # alone (no trail) stops there; walked along the graph (8-9-10-11), it is a slope.
    n = 10
    xy = {i: (100.0 * i, 0.0) for i in range(n)} | {10: (900.0, 100.0), 11: (950.0, 50.0)}
    links = [(i, i + 1) for i in range(n - 1)] + [(9, 10), (10, 11)]
    src = [a for a, b in links] + [b for a, b in links]
    dst = [b for a, b in links] + [a for a, b in links]
    edges = pl.DataFrame({"map": "m", "src": src, "dst": dst, "length": 100.0})
    xyz = np.array([[*xy[i], 0.0] for i in range(12)])
    nodes = pl.DataFrame({"map": "m", "waypoint": np.arange(12), "x": xyz[:, 0], "y": xyz[:, 1],
                          "z": 0.0})
    graph = Graph(np.array(src), np.array(dst), np.full(len(src), 100.0), xyz)
    spots = [Spot("Railgun", 11, (950.0, 50.0, 0.0))]
    shown = [demo(i, [9], ["Railgun"], [list(range(n))]) for i in range(3)]
    reached = {}
    for bridged in (False, True):
        task = paper_tasks([on_spots(d, spots, xyz, graph if bridged else None) for d in shown])[0]
        phase = task.train[0].phases[0]
        steps = [b in graph.exits(a) for a, b in zip(phase[:-1], phase[1:])]
        assert all(steps) == bridged   # without the graph, the step onto the spot is no edge
        field = PotentialField(FieldParams(desired="max", deposit=0.0)).fit(
            edges, nodes, task_patterns(task, "m"))
        reached[bridged], path = field.run_to_goal(0, 0, 11, 40)
    assert reached == {False: False, True: True}


def test_an_item_of_the_tasks_name_taken_at_another_spot_moves_no_goal():
    # the task: the Health in the far corner (6, 6), then the Railgun (0, 6). Another Health
    # lies on the way from (0, 0), at (3, 0). Counted by name, taking it would switch the
    # bot to the Railgun's field before its first goal, and taking the Railgun then to a
    # third situation no pattern showed: no field, the first goal never reached in order.
    # Counted by the goals reached, the bot walks on to the goal's own Health.
    health_a, health_b = node(6, 6), node(3, 0)
    spots = {health_a: [Spot("Health", health_a, (600.0, 600.0, 0.0))],
             health_b: [Spot("Health", health_b, (300.0, 0.0, 0.0))],
             RAILGUN: [Spot("Railgun", RAILGUN, (0.0, 600.0, 0.0))]}
    shown = [demo(i, [health_a, RAILGUN], ["Health", "Railgun"],
                  [line(start, (6, 6)), line((6, 6), (0, 6))])
             for i, start in enumerate([(6, 0), (6, 3), (5, 1)])]
    task = paper_tasks(shown)[0]
    edges, nodes, xyz = grid()
    field = PotentialField(FieldParams(desired="max")).fit(edges, nodes, task_patterns(task, "m"))
    clock = Clock(xyz, pl.DataFrame({"src": [], "dst": [], "speed": []}), 100.0)  # 1 s a move

    class ByName(TaskPhases):   # the count before: items of the task's names, in order
        def of(self, status):
            return super().of({k: v for k, v in status.items() if k != "reached"})

    done = {}
    for how in (ByName, TaskPhases):
        run = run_task(FieldAgent(field, np.random.default_rng(0)), node(0, 0), task.goals,
                       dict(FRESH), spots, how(task.goal_items), clock, 30.0)
        assert run.picked[0] == "Health"   # the one at (3, 0), on the way
        done[how] = run.solved
    assert done == {ByName: False, TaskPhases: True}


@pytest.mark.parametrize("scale, solved", [("slope", True), ("local", False)])
def test_a_task_bots_trail_weighs_as_its_fields_slope_not_its_height(scale, solved):
    # two demonstrations of 40 steps reach the goal G from two sides, along corridors A and
    # B whose last rooms a1, b1 adjoin; from G a drop leads down to a2. The bot comes along
    # A: at a1 the goal is one step up, b1 level. Weighed as the field's height (40), the
    # trail it just left at a2, one drop from G, outweighs that step: it turns to b1 and
    # walks down B, the trail behind it, twice the way before it turns. Weighed as the
    # field's slope around it (1 a step), it takes the step.
    k = 40
    g, a, b = k - 1, list(range(k - 1)), list(range(k, 2 * k - 1))[::-1]
    links = [*zip(a[:-1], a[1:]), *zip(b[:-1], b[1:]), (a[-1], g), (b[-1], g), (a[-1], b[-1])]
    src = [x for x, y in links] + [y for x, y in links] + [g]
    dst = [y for x, y in links] + [x for x, y in links] + [a[-2]]   # the drop, one way
    edges = pl.DataFrame({"map": "m", "src": src, "dst": dst, "length": 100.0})
    nodes = pl.DataFrame({"map": "m", "waypoint": np.arange(2 * k - 1),
                          "x": 100.0 * np.arange(2 * k - 1), "y": 0.0, "z": 0.0})
    pats = pl.DataFrame({"map": "m", "pattern": [0] * k + [1] * k, "situation": 0,
                         "step": list(range(k)) * 2, "waypoint": a + [g] + b + [g]})
    field = PotentialField(FieldParams(desired="max", trail_scale=scale)).fit(edges, nodes, pats)
    ok, path = field.run_to_goal(0, 0, g, 2 * k)
    assert ok == solved
    if solved:
        assert len(path) - 1 == k - 1   # the demonstrated way
