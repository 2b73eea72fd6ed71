"""One evaluation fold, end to end: refit on its training demos, score its test demos.

Everything a model learns is refit from the fold's training frames only:
the Neural Gas prototypes and their spaces (:mod:`.refit`, the cluster
stage's own fit path), the movement primitives (the extract stage's k-means,
so the action vocabulary is the training demos'), the graph tables (the graph
stage's builders and smoothing), eq. 4's weights (an inner split of the
training demos) and the potential field. The held-out frames meet them only
through the nearest prototype and primitive and the metrics.

:func:`run_fold` is module-level and takes one picklable :class:`FoldJob`, so
folds go through the framework's executor (``ctx.map``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import polars as pl

from stages.learn import eq4
from stages.learn.graph_tables import coordinates, living, policy_from
from stages.learn.inventory import ITEM_CLASSNAMES, canonical_name
from stages.learn.potential_field import PotentialField

from . import humanness, refit, splits as S, tasks as T
from . import bc_action, next_move
from . import move_features as MF
from . import freeplay as FP
from .agents import AGENTS, BayesAgent, FieldAgent, Graph, RandomWalk, ShortestPath
from .curve import learning_curve
from .metrics import js_divergence
from .predict import Upstream, inner_builder, prediction_sums, tables_for
from .rollouts import FRESH, Clock, Situations, edge_speeds, run_task, visit_counts


SUM_SCHEMA = {"segment": pl.Int64, "steps": pl.Int64, "bits": pl.Float64, "hits": pl.Float64,
              "covered": pl.Int64, "unseen": pl.Int64, "seen_bits": pl.Float64}


KEY = ["demo_id", "client", "frame"]
ACTIONS = [*KEY, "yaw", "pitch", "forward", "side", "up", "terminal"]
STATES = [*KEY, "map", "time_s", "segment", "x", "y", "z", "alive", "health", "armor",
          "inventory", "has_weapon"]
#: a frame a fold can use has all of these (the cluster stage assigned it)
PLACED = ["map", "waypoint", "x", "y", "z", "time_s", "segment"]


@dataclass(frozen=True)
class MapSource:
    """Where the rows of one map come from: handles on the upstream tables
    (``ctx.ref``), read in the worker that runs the fold."""

    map: str
    assignments: Any
    states: Any
    actions: Any
    pickups: pl.DataFrame
    world: dict[str, pl.DataFrame] | None
    folds: int
    announced: pl.DataFrame | None = None  # task lines (``paper.announced``) of the map's demos

    def load(self, actions: bool = True) -> MapData:
        """The map's rows (``actions=False``: no actions, for a reader of waypoints alone)."""
        a = pl.from_arrow(self.assignments.read(where={"map": self.map})).drop_nulls(PLACED)
        demos = a["demo_id"].unique().sort().to_list()
        st = pl.from_arrow(self.states.read(STATES, where={"map": self.map}))
        if not actions:
            return MapData(self.map, a, st, pl.DataFrame(), self.pickups, self.world, self.folds)
        act = pl.from_arrow(self.actions.read(ACTIONS, where={"demo_id": demos}))
        return MapData(self.map, a, st, act.join(st.select(KEY), on=KEY, how="semi"),
                       self.pickups, self.world, self.folds)


@dataclass
class MapData:
    """The rows of one map a fold is cut from."""

    map: str
    assignments: pl.DataFrame
    states: pl.DataFrame
    actions: pl.DataFrame
    pickups: pl.DataFrame
    world: dict[str, pl.DataFrame] | None = None
    folds: int = 1


@dataclass(frozen=True)
class FoldJob:
    """One fold to run: its plan entry ``(map, fold, test demos, kind)`` of
    :func:`splits.plan`, where its map's rows come from, the evaluate params,
    upstream, and whether it draws the map's learning curve."""

    entry: tuple
    source: MapSource
    params: Any
    up: Upstream
    with_curve: bool


@dataclass
class FoldResult:
    """What one fold gives the stage: per-segment sums of every prediction metric,
    the runs, and the samples the stage pools per map."""

    map: str
    test_demo: str
    sums: list[pl.DataFrame]
    runs: list[dict]
    spawns: list[dict]
    info: dict
    waypoints: pl.DataFrame
    human_samples: dict[str, list[float]] = field(default_factory=dict)
    agent_samples: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    visits: dict[str, np.ndarray] = field(default_factory=dict)
    curve: list[dict] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    free: dict[str, list] = field(default_factory=dict)  # goal-free walks (``freeplay``)


@dataclass
class Fold:
    """A fold's refit representation and models."""

    split: S.Split
    train: pl.DataFrame
    test: pl.DataFrame
    protos: dict[str, pl.DataFrame]
    spaces: Any
    centers: dict[str, np.ndarray]
    primitives: np.ndarray
    tables: dict[str, pl.DataFrame]
    policy: Any
    weights: np.ndarray
    weights_info: dict
    warnings: list[str]
    eq4_inner: list = field(default_factory=list)  # (steps, log factors) of eq. 4's inner folds

    @property
    def k(self) -> int:
        return len(self.primitives)


def make_fold(split: S.Split, data: MapData, up: Upstream, seed: int, fit_eq4: bool = True) -> Fold:
    """The fold's refit; ``fit_eq4=False`` leaves out eq. 4's fitted weights (inner folds
    that rebuild the tables three times; the paper weights stand in): the paper protocol's
    task bots never read them."""
    r = refit.refit_all(data.states, split.train, split.test, up.cluster)
    ex = up.extract
    train, test, prims, w2 = refit.refit_primitives(
        data.actions, r.train, r.test, k=ex.n_primitives, minibatch_above=ex.minibatch_above,
        seed=ex.seed, max_fit_rows=ex.max_fit_rows)
    k = len(prims)
    tables = tables_for(train, r.protos, up, k)
    policy = policy_from(tables, r.protos["states"], selection="roulette", seed=seed, n_primitives=k)
    inner: list = []
    if fit_eq4:
        weights, info = eq4.fit_for_map(living(train), inner_builder(tables, r.protos, up, k), seed,
                                        inner)
    else:
        weights, info = np.asarray(eq4.PAPER), {"fitted": False, "reason": "not fitted"}
    return Fold(split=split, train=train, test=test, protos=r.protos, spaces=r.spaces,
                centers=r.centers, primitives=prims, tables=tables, policy=policy, weights=weights,
                weights_info=info, warnings=r.warnings + w2, eq4_inner=inner)


def _tagged(sums: dict[str, dict[str, pl.DataFrame]], map_name: str, test_demo: str
            ) -> list[pl.DataFrame]:
    return [df.select(pl.col(c).cast(t) for c, t in SUM_SCHEMA.items())
            .with_columns(metric=pl.lit(metric), model=pl.lit(model), map=pl.lit(map_name),
                          test_demo=pl.lit(test_demo))
            for metric, by_model in sums.items() for model, df in by_model.items()]


def _world_for(data: MapData) -> tuple[pl.DataFrame | None, pl.DataFrame | None, pl.DataFrame | None]:
    w = data.world or {}
    return w.get("spawns"), w.get("items"), w.get("pickups")


@dataclass
class Course:
    """What a fold's Table-1 runs go through: its tasks, the spawn points they also
    start from, and the item spots (all, and by waypoint)."""

    tasks: list[T.Task]
    spawns: T.Spawns
    spots: list[T.Spot]
    by_node: dict[int, list[T.Spot]]
    test_pickups: pl.DataFrame | None = None  # the held-out players' pickups (``pickup_rows``)

    @property
    def starts(self) -> list[tuple[int, tuple | None]]:
        """SP 0 (the human's own start, ``None``) and the spawn points, ranked 1.."""
        return [(0, None)] + [(i + 1, (n, xyz)) for i, (n, xyz)
                              in enumerate(zip(self.spawns.nodes, self.spawns.xyz))]


def _runs(fold: Fold, data: MapData, p, up: Upstream, result: FoldResult, forward=None) -> None:
    """Table-1 runs of the five agents on the fold's tasks, from SP 0-4."""
    sp = fold.split
    wp_xyz = coordinates(fold.protos["waypoints"], "waypoint")
    course = _course(fold, data, p, wp_xyz)
    spawns = course.spawns
    result.spawns = spawn_rows(sp.map, sp.test_demo, spawns)
    result.warnings += [f"{sp.map}: {n}" for n in spawns.notes]
    if not course.tasks:
        result.warnings.append(f"{sp.map}: held-out demos without item pickups yield no Table-1 task")
    walk, field = walk_of(fold, up, wp_xyz), _fold_field(fold, up)
    fm = forward_model(p.bayes_forward, forward)
    result.info["bayes_forward"] = fm  # which model made this fold's "bayes" rows
    if fm != p.bayes_forward:
        result.warnings.append(f"{sp.map}/{sp.test_demo}: bayes_forward {p.bayes_forward!r} was not "
                               f"fitted on this fold (no training choice to learn from); the bayes "
                               f"agent uses the graph's P(s'|s)")
    paths, sp0 = _agent_runs(fold, p, course, walk, field, result.runs, forward, fm)
    if p.free_play:
        result.free = _free_runs(fold, data, p, course, walk, field)
    _humanness(course, paths, sp0, walk.graph, wp_xyz, result)
    result.info["tasks"] = len(course.tasks)
    result.info["spawn_source"] = spawns.source
    result.info["item_spots"] = len(course.spots)


def forward_model(wanted: str, forward) -> str:
    """The bayes agent's P(s'|s): ``wanted`` where the fold's next-waypoint models have it,
    else ``graph`` (``bc`` is None when no sampled choice was among the candidates)."""
    return wanted if forward is not None and wanted in forward.models else "graph"


def spawn_rows(map_name: str, test_demo: str, spawns: T.Spawns) -> list[dict]:
    """The ``spawns`` table's rows of SP 1.."""
    return [{"map": map_name, "test_demo": test_demo, "spawn": i + 1, "x": float(x), "y": float(y),
             "z": float(z), "source": spawns.source, "respawns": int(c)}
            for i, ((x, y, z), c) in enumerate(zip(spawns.xyz, spawns.counts))]


def waypoint_rows(fold: Fold, test_demo: str) -> pl.DataFrame:
    """The ``waypoints`` table's rows: the fold's refit waypoints its runs' paths name."""
    return fold.protos["waypoints"].select(
        "map", pl.lit(test_demo).alias("test_demo"), pl.col("waypoint").cast(pl.Int32),
        *[pl.col(c).cast(pl.Float32) for c in ("x", "y", "z")])


def _course(fold: Fold, data: MapData, p, wp_xyz: np.ndarray) -> Course:
    """The fold's tasks (pickups of its held-out demos), spawn points and item spots."""
    matched = _world_for(data)[2]
    test_pick = T.pickup_rows(fold.test, data.pickups, matched)
    per_fold = -(-p.max_tasks // max(data.folds, 1))  # the map's budget, spread over its folds
    tasks = T.tasks(fold.test, test_pick, data.states, wp_xyz, p.max_goals, per_fold, p.seed)
    course = course_with(tasks, fold, data, p, wp_xyz)
    course.test_pickups = test_pick
    return course


def course_with(tasks: list[T.Task], fold: Fold, data: MapData, p, wp_xyz: np.ndarray) -> Course:
    """``tasks`` with the spawn points and item spots: the map's own where the world stage
    read it, else what the training demos show."""
    spawns_t = _world_for(data)[0]
    if spawns_t is not None and spawns_t.filter(pl.col("classname") == "info_player_deathmatch").height:
        spawns = T.bsp_spawns(spawns_t, fold.train, wp_xyz, p.n_spawns)
    else:
        spawns = T.data_spawns(fold.train, wp_xyz, p.n_spawns)
    spots = item_spots(fold.train, data, wp_xyz)
    by_node: dict[int, list[T.Spot]] = {}
    for s in spots:
        by_node.setdefault(s.node, []).append(s)
    return Course(tasks, spawns, spots, by_node)


def item_spots(train: pl.DataFrame, data: MapData, wp_xyz: np.ndarray) -> list[T.Spot]:
    """The item spots of a map: its entities where the world stage read it, else where the
    ``train`` rows took items (Table 1's, and ``bc``'s in the folds and the model stage)."""
    _spawns_t, items_t, matched = _world_for(data)
    if items_t is not None and items_t.height:
        return T.bsp_spots(items_t, wp_xyz, ITEM_CLASSNAMES)
    return T.data_spots(T.pickup_rows(train, data.pickups, matched), wp_xyz)


@dataclass
class Walk:
    """What a fold's agents walk on and with: the graph, the clock, the situations, the
    weapon of interest and the bayes agent's reach."""

    graph: Graph
    clock: Clock
    situations: Situations
    woi: str
    reach: float


def walk_of(fold: Fold, up: Upstream, wp_xyz: np.ndarray) -> Walk:
    t = fold.tables
    e = t["edges"]
    graph = Graph(e["src"].to_numpy(), e["dst"].to_numpy(), e["length"].fill_null(1.0).to_numpy(),
                  wp_xyz)
    speeds, overall = edge_speeds(fold.train, "waypoint")
    return Walk(graph, Clock(wp_xyz, speeds, overall),
                Situations(fold.spaces.situations, fold.centers["situation"]),
                canonical_name(up.extract.weapon_of_interest),
                float(t["smoothing"].filter(pl.col("table") == "waypoint_transitions")["reach"].max() or 0))


def _fold_field(fold: Fold, up: Upstream) -> PotentialField:
    t = fold.tables
    return PotentialField(up.model.field_params(), lazy=True).fit(  # only the situations runs meet
        t["edges"], t["nodes"], t["patterns"],
        fold.protos["situations"].select("situation", "health", "armor", "vector"))


def _free_runs(fold: Fold, data: MapData, p, course: Course, walk: Walk,
               field: PotentialField) -> dict[str, list]:
    """Each agent's goal-free walk from each held-out segment's start, and the humans'
    pickups over the same time (:mod:`.freeplay`)."""
    starts = FP.starts(fold.test, course.test_pickups, data.states)
    out: dict[str, list] = {"human": [s.human for s in starts]}
    for code, name in enumerate(FP.FREE_AGENTS):
        out[name] = []
        for i, s in enumerate(starts):
            rng = np.random.default_rng([p.seed, fold.split.fold, i, code, 11])
            agent = _agent(name, field, walk.graph, fold, rng, s.xyz, walk.reach)
            out[name].append(FP.free_play(agent, s.node, s.status, course.by_node, walk.situations,
                                          walk.clock, s.human.seconds, walk.woi))
    return out


def _agent_runs(fold: Fold, p, course: Course, walk: Walk, field: PotentialField,
                runs: list[dict], forward=None, fm: str = "graph"
                ) -> tuple[dict[str, list[list[int]]], dict[str, list[list[int]]]]:
    """Every agent on every task from every start; appends one row per run to ``runs``
    and returns each agent's paths (all starts, task by task) and those from SP 0."""
    sp = fold.split
    graph, clock, situations, woi, reach = (walk.graph, walk.clock, walk.situations, walk.woi,
                                            walk.reach)
    paths: dict[str, list[list[int]]] = {a: [] for a in AGENTS}
    sp0: dict[str, list[list[int]]] = {a: [] for a in AGENTS}
    for task in course.tasks:
        for rank, start in course.starts:
            node, xyz = (task.start_node, task.start_xyz) if start is None else start
            status = task.start_state if start is None else FRESH
            for code, name in enumerate(AGENTS):
                rng = np.random.default_rng([p.seed, sp.fold, task.task, rank, code])
                agent = _agent(name, field, graph, fold, rng, xyz, reach, forward=forward,
                               forward_model=fm)
                run = run_task(agent, int(node), task.goals, dict(status), course.by_node, situations,
                               clock, p.limit_s, woi)
                paths[name].append(run.path)
                if rank == 0:
                    sp0[name].append(run.path)
                runs.append({
                    "map": sp.map, "test_demo": sp.test_demo, "model": name, "task": task.task,
                    "spawn": rank, "start": int(node), "goals": list(task.goals),
                    "goal_items": list(task.goal_items), "goals_reached": run.goals_reached,
                    "solved": run.solved, "time_s": None if np.isnan(run.time_s) else run.time_s,
                    "human_s": task.human_s, "moves": len(run.path) - 1, "flagged": agent.flagged,
                    "picked": run.picked, "path": T.collapse(run.path).tolist(),
                    "human_path": list(task.human_path), "segment": task.segment})
    return paths, sp0


def _humanness(course: Course, paths: dict[str, list[list[int]]], sp0: dict[str, list[list[int]]],
               graph: Graph, wp_xyz: np.ndarray, result: FoldResult) -> None:
    """The humans' and the agents' (from SP 0) path samples, and per task the entries
    into each waypoint of the human's walk and of each agent's runs."""
    junction = np.bincount(graph.src, minlength=graph.n) >= 3  # waypoints with 3+ exits
    human_paths = [list(task.human_path) for task in course.tasks]
    result.human_samples = humanness.samples(human_paths, wp_xyz, junction)
    result.agent_samples = {a: humanness.samples(sp0[a], wp_xyz, junction) for a in AGENTS}
    per, n_tasks = len(course.starts), len(course.tasks)
    result.visits = {"human": np.array([visit_counts([h], graph.n) for h in human_paths]).reshape(-1, graph.n),
                     **{a: np.array([visit_counts(paths[a][i * per:(i + 1) * per], graph.n)
                                     for i in range(n_tasks)]).reshape(-1, graph.n)
                        for a in AGENTS}}


def _agent(name: str, field: PotentialField, graph: Graph, fold: Fold, rng, xyz, reach: float,
           policy=None, forward=None, forward_model: str = "graph"):
    if name == "potential_field":
        return FieldAgent(field, rng)
    if name == "pheromone_only":
        return FieldAgent(field, rng, explore=True)
    if name == "random_walk":
        return RandomWalk(graph, rng)
    if name == "shortest_path":
        return ShortestPath(graph)
    return BayesAgent(policy or fold.policy, fold.primitives, fold.spaces.states,
                      fold.centers["state"], graph, rng, xyz, reach, forward, forward_model)


def next_move_sums(fold: Fold, data: MapData, p) -> tuple[dict[str, pl.DataFrame], dict, object]:
    """``ppm``, ``bc`` and ``entropy_rate`` on the fold (:mod:`.next_move`); ``bc`` reads
    the item spots Table 1 uses (the map's, else the training pickups')."""
    wp_xyz = coordinates(fold.protos["waypoints"], "waypoint")
    spots = item_spots(fold.train, data, wp_xyz)
    ctx = MF.context(spots, fold.tables["edges"], wp_xyz, data.states, data.pickups)
    return next_move.next_move_sums(fold.train, fold.test, fold.tables, ctx,
                                    fold.protos["waypoints"].height, p.eps, p.seed)


def run_fold(job: FoldJob) -> FoldResult | str:
    """One fold, refit and scored. A fold with nothing to train or test on returns
    the warning that says so."""
    p, up = job.params, job.up
    data = job.source.load()
    split = S.make_split(data.assignments, *job.entry, tail_frac=p.tail_frac)
    S.assert_disjoint(split)
    if not split.test.height or split.train.height < 2:
        return f"{split.map}/{split.test_demo}: nothing to train or test on, skipped"
    fold = make_fold(split, data, up, p.seed)
    sp = fold.split
    result = FoldResult(map=sp.map, test_demo=sp.test_demo, sums=[], runs=[], spawns=[], info={},
                        waypoints=pl.DataFrame(), warnings=[f"{sp.map} refit: {w}" for w in fold.warnings])
    bc = bc_action.fold_scorer(fold, data.states, p.seed) if p.bc_action else None
    sums = prediction_sums(fold.tables, fold.train, fold.test, fold.protos, fold.policy, fold.weights,
                           p.eps, extra={"bc_action": bc} if bc is not None else None)
    extra, facts, forward = next_move_sums(fold, data, p)  # forward: the fold's ppm and bc
    result.info.update(facts)
    sums["next_waypoint"].update(extra)
    result.sums = _tagged(sums, sp.map, sp.test_demo)
    _runs(fold, data, p, up, result, forward)
    train_hist = np.bincount(living(fold.train)["primitive"].drop_nulls().to_numpy(), minlength=fold.k)
    test_hist = np.bincount(living(fold.test)["primitive"].drop_nulls().to_numpy(), minlength=fold.k)
    shift = js_divergence(train_hist, test_hist) if train_hist.sum() and test_hist.sum() else None
    result.info.update({
        "map": sp.map, "test_demo": sp.test_demo, "split": sp.kind, "test_demos": list(sp.test_demos),
        "train_demos": sp.train_demos, "train_frames": sp.train.height, "test_frames": sp.test.height,
        "waypoints": fold.protos["waypoints"].height, "states": fold.protos["states"].height,
        "primitives": fold.k, "vocabulary_jsd": shift, "eq4_weights": [float(w) for w in fold.weights],
        "eq4_fitted": bool(fold.weights_info.get("fitted")),
        "spawns": [s["spawn"] for s in result.spawns]})
    result.waypoints = waypoint_rows(fold, sp.test_demo)
    if job.with_curve:
        result.curve = learning_curve(fold, up, p, sums)
    return result
