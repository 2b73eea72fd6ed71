"""The paper protocol's tasks and movement patterns on planted demonstrations."""

from __future__ import annotations

import numpy as np

from stages.evaluation.paper import paper_tasks, task_patterns
from stages.evaluation.tasks import Task, _phases


class Inventory:
    """Situations that tell apart what is held: a Railgun, a Body Armor (armor > 0)."""

    def of(self, status: dict) -> int:
        return 10 * ("Railgun" in status["inventory"]) + (status["armor"] > 0)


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


def test_each_pickup_that_changes_the_situation_starts_the_next_pattern_in_the_new_one():
    t = paper_tasks([demo(0, [3, 7], ["Railgun", "Body Armor"], [[1, 2, 3], [3, 5, 7]])])[0]
    p = task_patterns(t, FRESH, Inventory(), "m")
    by = {k: g.sort("step") for (k,), g in p.group_by(["pattern"])}
    assert by[0]["situation"].unique().to_list() == [0]          # fresh: nothing held
    assert by[0]["waypoint"].to_list() == [1, 2, 3]               # ends on the Railgun
    assert by[1]["situation"].unique().to_list() == [10]         # the Railgun is held
    assert by[1]["waypoint"].to_list() == [3, 5, 7]               # and heads for the armor


def test_a_pickup_the_situations_do_not_tell_apart_continues_the_pattern_through_its_goal():
    t = paper_tasks([demo(0, [3, 7], ["Shells", "Railgun"], [[1, 2, 3], [3, 5, 7]])])[0]
    p = task_patterns(t, FRESH, Inventory(), "m")
    assert p["pattern"].unique().to_list() == [0]
    assert p.sort("step")["waypoint"].to_list() == [1, 2, 3, 5, 7]  # rises through shells' node
