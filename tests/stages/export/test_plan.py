"""Episodes, tasks and data files of an export, on planted segments and pickups."""

from __future__ import annotations

import polars as pl

from stages.export import plan

# demo a, client 0: a life (0-4), dead (5-6), a respawn (7-9) cut by a teleport (10-11);
# demo b, client 1: one life (3-5)
SEGMENTS = [  # demo, client, segment, first frame, length, break_reason, alive, inventory
    ("a", 0, 0, 0, 5, "start", True, ["Blaster"]),
    ("a", 0, 1, 5, 2, "death", False, ["BFG10K"]),
    ("a", 0, 2, 7, 3, "respawn", True, ["Blaster", "Railgun"]),
    ("a", 0, 3, 10, 2, "teleport", True, []),
    ("b", 1, 4, 3, 3, "start", True, ["Shotgun"]),
]


def planted_states() -> pl.LazyFrame:
    rows = []
    for demo, client, seg, first, n, why, alive, inv in SEGMENTS:
        for k in range(n):
            rows.append({"demo_id": demo, "client": client, "map": "q2dm1", "segment": seg,
                         "frame": first + k, "time_s": (first + k) / 10,
                         "break_reason": why if k == 0 else None, "alive": alive, "inventory": inv})
    return pl.DataFrame(rows, schema_overrides={"client": pl.Int16, "frame": pl.Int32}).lazy()


def pickups() -> pl.LazyFrame:
    return pl.DataFrame({
        "demo_id": ["a", "a", "a", "a", "a", "a", "b"],
        "client": [0, 0, 0, 0, 1, None, 1],
        "frame": [3, 2, 6, 11, 2, 2, 4],
        "kind": ["pickup", "pickup", "pickup", "pickup", "pickup", "pickup", "print"],
        "item": ["Health", "Railgun", "Body Armor", "Quad Damage", "Shells", "Cells", "hi"],
    }, schema_overrides={"client": pl.Int16, "frame": pl.Int32}).lazy()


def test_episodes_are_the_living_segments_with_their_lives_and_index_ranges():
    eps = plan.episodes(planted_states())
    assert eps["segment"].to_list() == [0, 2, 3, 4]
    assert eps["episode_index"].to_list() == [0, 1, 2, 3]
    assert eps["length"].to_list() == [5, 3, 2, 3]
    assert eps["life"].to_list() == [1, 2, 2, 1]  # the teleport cuts a life, not a new one
    assert eps["break_reason"].to_list() == ["start", "respawn", "teleport", "start"]
    assert eps["first_frame"].to_list() == [0, 7, 10, 3]
    assert eps["last_frame"].to_list() == [4, 9, 11, 5]
    assert eps["dataset_from_index"].to_list() == [0, 5, 8, 10]
    assert eps["dataset_to_index"].to_list() == [5, 8, 10, 13]


def test_a_task_is_the_pickups_of_its_episode_in_frame_order():
    eps = plan.episodes(planted_states())
    tasks = plan.pickup_tasks(eps, pickups())
    # frame 6 fell while dead, client 1 of demo a has no episode, a null client is nobody's
    assert tasks["task"].to_list() == ["Railgun > Health", "free play", "Quad Damage", "free play"]
    table = plan.task_table(tasks)
    assert table.rows() == [(0, "free play"), (1, "Railgun > Health"), (2, "Quad Damage")]


def test_the_inventory_vector_has_the_items_living_frames_hold():
    assert plan.inventory_items(planted_states()) == ("Blaster", "Railgun", "Shotgun")


def test_files_take_whole_episodes_until_full():
    eps = plan.episodes(planted_states())
    assert [f["episode_index"].to_list() for f in plan.files(eps, 6)] == [[0, 1], [2, 3]]
    assert [f["episode_index"].to_list() for f in plan.files(eps, 4)] == [[0], [1], [2, 3]]
    assert [f["episode_index"].to_list() for f in plan.files(eps, 100)] == [[0, 1, 2, 3]]
    assert plan.files(eps.clear(), 4) == []
