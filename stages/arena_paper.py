"""The arena's ``protocol = "paper"``: the evaluate stage's paper protocol, set up for the game.

For one map, :func:`paper_bots` runs the paper protocol's own preparation
(``stages.evaluation.paper.prepare``: the fold refit on all the map's demos,
the demonstrated tasks, their item spots) and fits each task's field
(``paper.task_field``), nothing reimplemented. Tasks are the demonstrations a
task line announces (``pipeline demonstrate``'s scripted stand-in), solved
ones only (``solved_only``); a map without task lines gets the tasks of its
demos' pickups, as offline. Each task's goals become the map's item entities
(``paperbot.goal_entities``) and its bot a ``paperbot.TaskKnowledge``.

:func:`reference_demos` tells the demonstrator's demos (a task line) from the
others (human) for the humanness rows, which are kept apart.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import polars as pl


def _eval_params(p):
    """The evaluate stage's params for the paper protocol in game: its defaults, with the
    arena's goals per task, spawns and time limit, and ``paper_max_tasks`` demonstrated tasks
    (0: all; a larger number, paper's seeded sample).

    Defaults, not evaluate's resolved params, on purpose: evaluate is not upstream of the
    arena (the arena must not wait for evaluate's folds), so its params are not in the
    arena's cache key, and ``ctx.params("evaluate")`` is refused; a params.toml change to
    evaluate would otherwise change the arena's fields under an unchanged key. What the arena
    changes of them are its own params, in its key."""
    from .evaluate import Params as EvalParams

    return replace(EvalParams(), max_goals=p.max_goals, n_spawns=p.spawns, limit_s=p.paper_limit_s,
                   max_tasks=p.paper_max_tasks)


def _source(ctx, map_name: str):
    """The paper job's source of one map, as the evaluate stage reads it (one fold: all its
    placed demos)."""
    from .evaluation.sources import map_sources
    from .evaluation import fold as F

    a = pl.from_arrow(ctx.table("cluster", "assignments", ["demo_id", *F.PLACED]))
    a = a.drop_nulls(F.PLACED).filter(pl.col("map") == map_name)
    return map_sources(ctx, {map_name: set(a["demo_id"].unique().to_list())}, {map_name: 1})[map_name]


def reference_demos(ids: list[str], events: pl.DataFrame) -> set[str]:
    """Of the map's demo ``ids``, those that carry a demonstrator's task line; ``events``: the
    ingest events already read (``demo_id, client, frame, kind, text``)."""
    from .evaluation import paper

    ev = events.filter(pl.col("demo_id").is_in(ids)).select("demo_id", "client", "frame", "kind",
                                                            "text")
    return set(paper.announced(ev)["demo_id"].to_list())


def paper_bots(ctx, map_name: str, params, base, items, moves: MapMoves | None = None):
    """The map's table-1 tasks and their bots' knowledge (module docstring):
    ``(tasks, PaperBots, info)``; ``moves``: the map's ladders and box test, for the legs."""
    from .client import table1
    from .client.paperbot import PaperBots, goal_entities, task_knowledge
    from .evaluate import upstream_of
    from .evaluation import paper

    up = upstream_of(ctx)
    setup = paper.prepare(paper.PaperJob(_source(ctx, map_name), _eval_params(params), up),
                          solved_only=True)
    moves = MapMoves() if moves is None else moves
    # navigation moves failed (at first, those a client cannot make), shared by the map's tasks
    bots, tasks, failed = PaperBots(), [], unmakeable(moves, base.nav)
    rest = item_rests(moves, items)
    who = "demonstrator" if setup.source == "announced" else "human"
    spots = {(s.node, s.item): s.xyz for s in setup.course.spots}
    like = None
    for pt in setup.tasks:
        pt = own_spots(pt)
        xyz = np.array([spots.get((g, it), setup.wp_xyz[g])
                        for g, it in zip(pt.goals, pt.goal_items)])
        found = goal_entities(pt.goal_items, xyz, items)
        missing = [s.note for s in found if s.entity is None]
        if missing:
            bots.notes.append(f"{map_name}: paper task {pt.task} ({' > '.join(pt.goal_items)}) "
                              f"not played: {'; '.join(missing)}")
            continue
        shown = pt.train + (() if pt.in_sample else (pt.held_out,))
        t = table1.Task(len(tasks), who, tuple(s.entity for s in found), float(pt.held_out.human_s),
                        tuple(float(d.human_s) for d in shown), pt.task)
        field_ = paper.task_field(pt, setup.fold, up, like)  # one graph's distances per map
        like = field_ if like is None else like
        bots.knowledge[t.task] = task_knowledge(
            base, field_, setup.fold.policy, len(pt.goals),
            {"map": map_name, "protocol": "paper", "paper_task": pt.task}, moves.ladders,
            moves.clear, failed, items, rest, moves.liquid, moves.climb_at)
        tasks.append(t)
    info = {"map": map_name, "task_source": setup.source, "tasks": len(tasks),
            "demonstrated_tasks": len(setup.tasks),
            "demonstrations": sum(len(t.demo_s) for t in tasks),
            "waypoints": int(len(setup.wp_xyz))}
    return tasks, bots, info


def own_spots(pt):
    """``pt`` (a ``paper.PaperTask``) learning only from the demonstrations that took its
    goals where its held-out one did (the same item spots, in order).

    Announced tasks are grouped by their items' names (``paper_tasks(by_items=True)``), so
    two demonstrated tasks of one name and different items merge: urbanjungle's two BFG10K
    tasks (one at (568, 300), beside spawn 0, one at (2416, 2372)) made one field with two
    equal peaks (137 at each BFG's waypoint), and its bot, goal the far one, climbed from
    spawn 0 to the near one and circled it until the time limit (arena versions 6 and 7).
    A task no other demonstration shares runs in sample, as ``paper_tasks`` runs a task
    shown once."""
    same = tuple(d for d in pt.train if tuple(d.goals) == tuple(pt.goals))
    if len(same) == len(pt.train):
        return pt
    return replace(pt, train=same or (pt.held_out,))


@dataclass
class MapMoves:
    """What the task bots' leg driver knows of the map's BSP: its ladder brushes, a box test
    (``demonstrator.walkable``), the collision hull (for :func:`unmakeable`), a water test
    (``swim.in_water``: where a player swims) and where climbs start (``demonstrator.climbing``)."""

    ladders: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)))
    clear: Callable | None = None
    hull: object | None = None
    liquid: Callable | None = None
    climb_at: Callable | None = None  # where a climb starts (demonstrator.climbing)


def map_moves(bsp: bytes) -> MapMoves:
    """The map's :class:`MapMoves` from its BSP bytes."""
    from .client.demonstrator import climbing, walkable
    from .client.swim import in_water
    from .maps.bsp import open_bsp
    from .maps.collision import load_hull
    from .maps.navgraph import ladder_boxes

    hull = load_hull(open_bsp(bsp, "arena map"))
    return MapMoves(ladder_boxes(hull), walkable(hull), hull, in_water(hull), climbing(hull))


def unmakeable(moves: MapMoves, nav) -> list[tuple[int, int]]:
    """The navigation jumps (src, dst) a client cannot make, as the demonstrator judges them
    (``demonstrator.makeable_jumps``: no run-up room, or a ledge too high). The task bots'
    routes start with them priced out as failed moves (taken only when nothing else goes:
    the world's graph, unlike the demonstrator's, has no other way to some items)."""
    from .client.demonstrator import makeable

    if moves.hull is None or nav is None:
        return []
    jumps = [e for e, kind in nav.moves().items() if kind == "jump"]
    if not jumps:
        return []
    src, dst = np.array(jumps).T
    ok = makeable(moves.hull, nav.xyz[src], nav.xyz[dst])
    return [(int(a), int(b)) for a, b in zip(src[~ok], dst[~ok])]


def item_rests(moves: MapMoves, items) -> dict[tuple, tuple]:
    """Each item's origin (as the mapper placed it) to where a player stands to take it: the
    game drops the item onto the floor below (``navgraph.standing``). On city a Grenades'
    origin lies 56 qu above that floor, so the bot, comparing heights with the origin, took
    the item for one on another floor and never walked the last steps to it."""
    from .maps.navgraph import standing

    if moves.hull is None or not len(items):
        return {}
    xyz = np.array([e.origin for e in items], float)
    at = standing(moves.hull, xyz, item=True)
    return {tuple(e.origin): tuple(float(c) for c in a) for e, a in zip(items, at)}
