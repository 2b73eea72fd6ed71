"""Table 1 as the 2004 paper ran it: one bot per demonstrated task, run from SP 1-4.

The paper's humans were given a task, an item pickup sequence; each task's bot
was trained on that task's demonstrations (the waypoint map and the situations
learned from every position of the map), then run from four spawn points for
two minutes. Here:

* a **task** is a pickup sequence (the goal waypoints in order, ``Task.goals``)
  demonstrated by one or more segments of the map's demos (``tasks.tasks`` over
  all of them). Where it was demonstrated more than once, the last
  demonstration is held out: its time is the one runs are compared with, and
  no fit sees it. A task demonstrated once is run *in sample* (``in_sample``).
* its bot's **movement patterns** are the training demonstrations' walks, cut
  at each pickup and ending on the goal's item spot (``Task.phases``,
  :func:`on_spots`): in the paper a pattern ends where the state changes, and
  most changes are pickups, "implicitly defining item positions as the goals".
* its bot's **situation** is its progress on its task: how many of the task's
  goals it has reached, in order (:class:`TaskPhases`; an item of a goal's name
  taken at another spot moves no goal). The paper's state vector
  holds the inventory; the situation prototypes learned from all demos do not
  tell shells, shards or health apart, so a bot keyed by them would take a
  three-item task for one goal and head for its last item first. A pickup thus
  switches the field to the next goal's (Figure 6 of the paper).
* each phase's desired potentials count back from its goal
  (``desired="max"``, ``learn.potential_field.desired_potentials``): a task's
  demonstrations start from different spawns and part on the way, and the
  paper's sum halves at every fork, a local maximum the bot cannot leave.
* its avoid-the-past trail weighs as the field's slope around the bot
  (``trail_scale="slope"``), not its height: a phase's field climbs one unit a
  step to the length of its longest demonstration, so a trail weighed by that
  height (``"local"``, the all-demos model's) outweighs the last step onto a goal
  where demonstrations arrive from several sides, and turns the bot back down
  another demonstration's way.
* every phase is walkable on the graph (:func:`on_spots`): the step onto an item's
  spot that the player only reached for is walked along the graph's edges.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import polars as pl

from stages.learn.graph_tables import coordinates, policy_from
from stages.learn.potential_field import PotentialField
from stages.synth.tasks import parse_task_line

from . import splits as S
from . import tasks as T
from .agents import AGENTS
from . import fold as F
from .fold import FoldJob, MapSource, _agent, course_with, run_fold
from .predict import tables_for
from .rollouts import FRESH, run_task
from .tasks import Task

PROTOCOL = "paper"
HELD_OUT = "held_out"


@dataclass(frozen=True)
class PaperTask:
    """One demonstrated task: the demonstration runs are timed against, and those its bot learns."""

    task: int
    goals: tuple[int, ...]
    goal_items: tuple[str, ...]
    held_out: Task
    train: tuple[Task, ...]

    @property
    def in_sample(self) -> bool:
        return self.held_out in self.train


def paper_tasks(demonstrations: list[Task], by_items: bool = False) -> list[PaperTask]:
    """Group demonstrations by their goal sequence (or, ``by_items``, by the items' names:
    announced tasks, whose items' waypoints vary with the way the player came), in order of
    first appearance. A task's goals are those of the demonstration held out."""
    groups: dict[tuple, list[Task]] = {}
    for d in demonstrations:
        groups.setdefault(d.goal_items if by_items else d.goals, []).append(d)
    out = []
    for i, ds in enumerate(groups.values()):
        held = ds[-1]
        out.append(PaperTask(i, held.goals, held.goal_items, held, tuple(ds[:-1]) or (held,)))
    return out


class TaskPhases:
    """A task bot's situation: how many of the task's goals it has reached, in order.

    That is the runner's count (``status["reached"]``, :func:`~.rollouts.run_task`), not
    the items' names: a Health or a shard taken at another spot than the goal's moves no
    goal, and a situation that counted it would leave the bot in a situation no pattern
    showed, with no field, one goal short. A status without the count (outside a run)
    counts the task's items taken in order by name."""

    def __init__(self, items: tuple[str, ...]) -> None:
        self.items = tuple(items)

    def of(self, status: dict) -> int:
        if "reached" in status:
            return min(int(status["reached"]), len(self.items))
        k = 0
        for it in status.get("taken", ()):
            if k < len(self.items) and it == self.items[k]:
                k += 1
        return k


def task_patterns(task: PaperTask, map_name: str) -> pl.DataFrame:
    """The movement patterns of ``task``'s bot (graph ``patterns`` columns): one per
    demonstration and phase, in the situation of that phase (:class:`TaskPhases`)."""
    rows = [{"map": map_name, "pattern": i * len(task.goals) + k, "situation": k, "step": j,
             "waypoint": int(w)}
            for i, demo in enumerate(task.train) for k, phase in enumerate(demo.phases)
            for j, w in enumerate(phase)]
    return pl.DataFrame(rows, schema={"map": pl.String, "pattern": pl.Int32, "situation": pl.Int32,
                                      "step": pl.Int32, "waypoint": pl.Int32})


def on_spots(demo: Task, spots: list[T.Spot], wp_xyz: np.ndarray, graph=None) -> Task:
    """``demo`` with each goal moved to the waypoint of the item spot it took: the nearest
    spot of that item. A goal is an item taken, and an agent takes it at its spot's waypoint;
    where the player stood when it took it (up to ``ITEM_RADIUS`` away, from any side) is
    another waypoint on each demonstration.

    With ``graph`` (an :class:`~.agents.Graph`), each phase is made walkable: where it steps
    between waypoints no observed edge joins (onto the spot, which the player only reached
    for; from the last spot into the next phase), the graph's shortest way is put in. A
    pattern whose last step is no edge ends in a peak one edge short of its goal, which the
    bot reaches and cannot leave except by its trail, away from the goal."""
    goals, phases = [], []
    for goal, item, phase in zip(demo.goals, demo.goal_items, demo.phases or [()] * len(demo.goals)):
        same = [s for s in spots if s.item == item]
        node = (min(same, key=lambda s: float(((wp_xyz[s.node] - wp_xyz[goal]) ** 2).sum())).node
                if same else goal)
        goals.append(int(node))
        if graph is None:  # the stood-at waypoint gives way to the spot's
            piece = list(phase[:-1]) if phase and phase[-1] == goal else list(phase)
        else:
            piece = list(phase)
        if phases:
            piece = [phases[-1][-1]] + (piece[1:] if piece and piece[0] == goal_before else piece)
        if not piece or piece[-1] != node:
            piece.append(int(node))
        phases.append(tuple(piece if graph is None else walkable(piece, graph)))
        goal_before = goal
    return replace(demo, goals=tuple(goals), phases=tuple(phases))


def walkable(nodes: list[int], graph) -> list[int]:
    """``nodes`` with the graph's shortest way put in wherever a step has no edge (a step
    to a waypoint the graph cannot reach stays as it is)."""
    out = [int(nodes[0])] if nodes else []
    for b in nodes[1:]:
        a, b = out[-1], int(b)
        if a != b and b not in graph.exits(a):
            hop = graph.predecessors_to(b)
            way, at = [], a
            while at != b and at >= 0 and len(way) <= graph.n:
                at = int(hop[at])
                way.append(at)
            if at == b:
                out += way[:-1]
        out.append(b)
    return out


def announced(events: pl.DataFrame) -> pl.DataFrame:
    """The task lines among ``events`` (kind ``print``): demo, client, frame and the items."""
    prints = events.filter(pl.col("kind") == "print").select("demo_id", "client", "frame", "text")
    rows = [(d, c, f, line.items) for d, c, f, t in prints.iter_rows()
            if (line := parse_task_line(t)) is not None]
    return pl.DataFrame(rows, schema={"demo_id": pl.String, "client": pl.Int16, "frame": pl.Int32,
                                      "items": pl.List(pl.String)}, orient="row")


def announced_segments(rows: pl.DataFrame, lines: pl.DataFrame) -> pl.DataFrame:
    """The segments a task line starts: each line's player's first segment after it."""
    key = ["demo_id", "client"]
    if not lines.height:
        return pl.DataFrame(schema={"demo_id": pl.String, "client": rows.schema["client"],
                                    "segment": rows.schema["segment"], "items": pl.List(pl.String)})
    firsts = (rows.group_by(*key, "segment").agg(pl.col("frame").min().alias("first"))
              .sort("first"))
    lines = lines.cast({"client": rows.schema["client"], "frame": pl.Int64}).sort("frame")
    hit = lines.join_asof(firsts.cast({"first": pl.Int64}), left_on="frame", right_on="first",
                          by=key, strategy="forward", check_sortedness=False)
    return (hit.drop_nulls("segment").select(*key, "segment", "items")
            .unique(subset=[*key, "segment"], keep="first", maintain_order=True))


@dataclass(frozen=True)
class PaperJob:
    """The paper protocol of one map: where its rows come from, evaluate's params, upstream."""

    source: MapSource
    params: Any
    up: Any


@dataclass
class PaperResult:
    """What one map's paper protocol gives the stage: its runs, spawns, waypoints, facts."""

    map: str
    runs: list[dict] = field(default_factory=list)
    spawns: list[dict] = field(default_factory=list)
    info: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    waypoints: pl.DataFrame | None = None  # the map's refit waypoints, ``test_demo = paper``
    potentials: pl.DataFrame | None = None  # the fields of the tasks a field bot failed (``field_rows``)


def run_job(job: FoldJob | PaperJob):
    """Whichever job it is: one function for the executor's map over the stage's jobs."""
    return run_paper(job) if isinstance(job, PaperJob) else run_fold(job)


@dataclass
class PaperSetup:
    """One map's paper protocol before any run: the refit fold (all the map's demos), its
    course (spawn points, item spots), its walk, the demonstrated tasks and where they came
    from (``announced`` task lines or ``pickups``). The arena's in-game Table 1 plays these."""

    fold: Any
    course: Any
    walk: F.Walk
    tasks: list[PaperTask]
    source: str
    wp_xyz: np.ndarray


def prepare(job: PaperJob, solved_only: bool = False) -> PaperSetup:
    """The map's fold and demonstrated tasks (module docstring). ``solved_only``: of the
    announced segments, only those whose pickups include the announced items in order, each
    cut to those pickups (a scripted demonstration that failed is no task, and an item it
    passed over on the way no goal: :func:`announced_pickups`)."""
    p, up = job.params, job.up
    data = job.source.load()
    rows = data.assignments
    demos = tuple(sorted(rows["demo_id"].unique().to_list()))
    split = S.Split(data.map, -1, demos, PROTOCOL, rows, rows.head(0))
    # (through the module: the tests spy on it); no task bot reads eq. 4's fitted weights
    fold = F.make_fold(split, data, up, p.seed, fit_eq4=False)
    wp_xyz = coordinates(fold.protos["waypoints"], "waypoint")
    train, source = fold.train, "pickups"
    segs = None
    if job.source.announced is not None and job.source.announced.height:
        segs = announced_segments(train, job.source.announced)
        if segs.height:  # the segments task lines announce, and those alone
            train, source = train.join(segs, on=["demo_id", "client", "segment"], how="semi"), "announced"
    picks = T.pickup_rows(train, data.pickups, (data.world or {}).get("pickups"))
    if solved_only and source == "announced":
        picks = announced_pickups(picks, segs)
    course = course_with([], fold, data, p, wp_xyz)
    walk = F.walk_of(fold, up, wp_xyz)
    shown = [on_spots(d, course.spots, wp_xyz, walk.graph)
             for d in T.tasks(train, picks, data.states, wp_xyz, p.max_goals, 0, p.seed)]
    tasks = paper_tasks(shown, by_items=source == "announced")
    if p.max_tasks and len(tasks) > p.max_tasks:  # a seeded sample, the repeated tasks first
        rng = np.random.default_rng([p.seed, len(tasks)])
        order = sorted(range(len(tasks)), key=lambda i: (tasks[i].in_sample, rng.random()))
        tasks = [tasks[i] for i in sorted(order[:p.max_tasks])]
    course.tasks = [t.held_out for t in tasks]
    return PaperSetup(fold, course, walk, tasks, source, wp_xyz)


def announced_pickups(picks: pl.DataFrame, segs: pl.DataFrame) -> pl.DataFrame:
    """``picks`` (``tasks.pickup_rows``) of the announced segments ``segs`` (with ``items``)
    cut to the announced items taken in order; a segment that did not take them all is
    dropped."""
    key = ["demo_id", "client", "segment"]
    want = {tuple(k): tuple(items) for *k, items in segs.select(*key, "items").iter_rows()}
    keep, ordered = [], picks.sort(T.KEY, maintain_order=True).with_row_index("_i")
    for k, g in ordered.group_by(key, maintain_order=True):
        items, at, rows = want.get(tuple(k), ()), 0, []
        for i, item in g.select("_i", "item").iter_rows():
            if at < len(items) and item == items[at]:
                rows.append(i)
                at += 1
        if items and at == len(items):
            keep += rows
    return ordered.filter(pl.col("_i").is_in(keep)).drop("_i")


def run_paper(job: PaperJob) -> PaperResult:
    """Every demonstrated task of the map, by its own bot, from SP 1-4 (module docstring)."""
    p, up = job.params, job.up
    setup = prepare(job)
    fold, course, tasks = setup.fold, setup.course, setup.tasks
    m = fold.split.map
    result = PaperResult(m, warnings=[f"{m} paper refit: {w}" for w in fold.warnings])
    result.spawns = F.spawn_rows(m, PROTOCOL, course.spawns)
    if not tasks:
        result.warnings.append(f"{m}: no demonstrated pickup task for the paper protocol")
    result.runs, result.potentials = _runs(tasks, fold, course, p, up, setup.walk)
    result.waypoints = F.waypoint_rows(fold, PROTOCOL)
    result.info = {"map": m, "tasks": len(tasks), "task_source": setup.source,
                   "in_sample": sum(t.in_sample for t in tasks),
                   "demonstrations": sum(len(t.train) + (not t.in_sample) for t in tasks)}
    return result


def task_field(task: PaperTask, fold, up, like: PotentialField | None = None) -> PotentialField:
    """``task``'s own potential field on the fold's graph: one slope per phase, counted back
    from its goal (``desired="max"``), its trail weighed by the slope (module docstring).
    ``like``: another task's field on the same graph, whose distances it reuses."""
    # a task's demonstrations come from several spawns and part on the way (desired_potentials);
    # its field is one slope per phase, as high as the longest demonstration (module docstring)
    patterns = task_patterns(task, fold.split.map)
    if like is not None:
        return like.with_patterns(patterns)
    params = replace(up.model.field_params(), desired="max", trail_scale="slope")
    t = fold.tables
    return PotentialField(params, lazy=True).fit(t["edges"], t["nodes"], patterns)


POTENTIALS = {"map": pl.String, "task": pl.Int32, "situation": pl.Int32, "waypoint": pl.Int32,
              "potential": pl.Float32}


def field_rows(map_name: str, task: int, f: PotentialField) -> pl.DataFrame:
    """The ``potentials`` table's rows of one task's field: per situation, every waypoint."""
    f.fit_all()
    n = f.potentials_.shape[1]
    return pl.DataFrame({"map": map_name, "task": task,
                         "situation": np.repeat(f.situations_, n),
                         "waypoint": np.tile(np.arange(n), len(f.situations_)),
                         "potential": f.potentials_.ravel()}, schema=POTENTIALS)


def _runs(tasks: list[PaperTask], fold, course, p, up, walk: F.Walk
          ) -> tuple[list[dict], pl.DataFrame]:
    """Each task's bot (a field and a policy of its demonstrations alone) and the three
    baselines on one graph, from every spawn point, fresh as a spawned player: the runs'
    rows, and the fields of the tasks whose field bot failed from a spawn (what the
    recording shows beside the failed runs)."""
    t, m = fold.tables, fold.split.map
    smoothing = up.graph.smoother().frozen(t["smoothing"])
    out, fields = [], [pl.DataFrame(schema=POTENTIALS)]
    graph_field = None  # the map's graph, its distances computed once for every task's field
    # the segments of every task's demonstrations, cut once from the map's rows: each task's
    # own cut then reads these, not every frame of the map
    segs = pl.DataFrame([(d.demo_id, d.client, d.segment) for task in tasks for d in task.train],
                        schema={"demo_id": pl.String, "client": fold.train.schema["client"],
                                "segment": fold.train.schema["segment"]}, orient="row")
    shown_rows = fold.train.join(segs.unique(), on=["demo_id", "client", "segment"], how="semi",
                                 maintain_order="left")
    for task in tasks:
        field_ = task_field(task, fold, up, graph_field)
        if graph_field is None:
            graph_field = field_
        failed = False
        phases = TaskPhases(task.goal_items)
        shown = _demonstration_rows(shown_rows, task.train)
        policy = policy_from(tables_for(shown, fold.protos, up, fold.k, smoothing, policy_only=True),
                             fold.protos["states"], selection="roulette", seed=p.seed,
                             n_primitives=fold.k)
        for rank, (node, xyz) in enumerate(zip(course.spawns.nodes, course.spawns.xyz), start=1):
            for code, name in enumerate(AGENTS):
                rng = np.random.default_rng([p.seed, task.task, rank, code, 7])
                agent = _agent(name, field_, walk.graph, fold, rng, xyz, walk.reach, policy)
                run = run_task(agent, int(node), task.goals, dict(FRESH), course.by_node, phases,
                               walk.clock, p.limit_s, walk.woi)
                failed |= name == "potential_field" and not run.solved
                h = task.held_out
                out.append({
                    "map": m, "test_demo": h.demo_id, "model": name, "task": task.task,
                    "spawn": rank, "start": int(node), "goals": list(task.goals),
                    "goal_items": list(task.goal_items), "goals_reached": run.goals_reached,
                    "solved": run.solved, "time_s": None if np.isnan(run.time_s) else run.time_s,
                    "human_s": h.human_s, "moves": len(run.path) - 1, "flagged": agent.flagged,
                    "picked": run.picked, "path": T.collapse(run.path).tolist(),
                    "human_path": list(h.human_path), "segment": h.segment,
                    "protocol": PROTOCOL, "in_sample": task.in_sample,
                    "demonstrations": len(task.train)})
        if failed:
            fields.append(field_rows(m, task.task, field_))
    return out, pl.concat(fields)


def _demonstration_rows(rows: pl.DataFrame, shown: tuple[Task, ...]) -> pl.DataFrame:
    """The frames of the demonstrations ``shown`` (their segments, start to last pickup)."""
    spans = pl.DataFrame([(d.demo_id, d.client, d.segment, *d.frames) for d in shown],
                         schema={"demo_id": pl.String, "client": rows.schema["client"],
                                 "segment": rows.schema["segment"], "f0": pl.Int64, "f1": pl.Int64},
                         orient="row")
    return (rows.join(spans, on=["demo_id", "client", "segment"])
            .filter(pl.col("frame").is_between(pl.col("f0"), pl.col("f1"))).drop("f0", "f1"))
