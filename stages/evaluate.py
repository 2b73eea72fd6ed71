"""The ``evaluate`` stage: how human-like are the learned bots, on demos they never saw.

Per map, each fold of :mod:`stages.evaluation.splits` (leave one demo out, or trajectory
tails for a map with one demo) **refits** everything a model learns from the
fold's training frames only (``refit="all"``, :mod:`stages.evaluation.refit`): the
cluster stage's Neural Gas prototypes (waypoints, situations, states: the
cluster stage's own ``run`` on the training frames of ``extract.states``),
the graph tables (``graph.build_tables``), the potential field and the
Bayesian policy. Held-out frames meet the refit models only through the
nearest prototype and the metrics, so no frame of a test demo reaches a
training table of the model it tests. The movement primitives (k-means over
actions, ``extract``) are fit on all demos: label-free, like a vocabulary.

``refit="waypoints"`` (the fallback without ``extract`` tables) refits only
the waypoints and keeps the cluster stage's situations and states, fit on all
demos without labels; ``"none"`` uses the cluster prototypes as they are.

Outputs ``metrics``, ``runs``, ``folds`` (``schemas/evaluate.py``) and
``report.md`` (``stages/report.py``). Deterministic for ``seed``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import polars as pl
import pyarrow as pa

from pipeline.stage import Stage
from schemas import evaluate as schema
from stages.evaluation import metrics as M
from stages.evaluation import rollouts as R
from stages.evaluation import refit
from stages.evaluation import splits as S
from stages.learn.bayes_policy import BayesPolicy
from stages.learn.graph_tables import build_tables
from stages.learn.potential_field import FieldParams, PotentialField


@dataclass(frozen=True)
class Params:
    """``min_demo_frames``: a demo counts towards leave-one-demo-out only with at
    least this many frames (600 = one minute at 10 Hz; 0 counts every demo);
    ``max_folds``: at most this many held-out demos per map, the longest (each
    fold refits the prototypes, so folds bound the cost; 0 = every demo);
    the prototypes, graph tables and potential field are refit with the cluster,
    graph and model stages' own parameters (``ctx.params``);
    ``max_tasks`` caps the pickup sequences simulated per fold (the earliest
    first) to bound the cost of the Table-1 analogue; ``bayes_selection`` is
    how the policy picks the next state in rollouts (``roulette`` explores,
    ``map`` is deterministic and can cycle between two states); ``pickups_only``
    makes only situation changes that gain an item, armor or health goals."""

    seed: int = 0
    min_demos: int = 2
    min_demo_frames: int = 600
    max_folds: int = 20
    tail_frac: float = 0.2
    eps: float = M.DEFAULT_EPS
    refit: Literal["all", "waypoints", "none"] = "all"
    max_goals: int = 3
    n_spawns: int = 4
    limit_s: float = R.LIMIT_S
    max_tasks: int = 40
    bayes_selection: Literal["map", "roulette"] = "roulette"
    pickups_only: bool = True


@dataclass(frozen=True)
class Upstream:
    """What the refit borrows from upstream: the cluster, graph and model stages'
    parameters (any objects with their fields) and the primitive count."""

    cluster: Any
    graph: Any
    field: FieldParams = FieldParams()
    n_primitives: int | None = None


@dataclass
class Fold:
    """One split with its refit tables and models."""

    split: S.Split
    index: int
    train: pl.DataFrame
    test: pl.DataFrame
    protos: dict[str, pl.DataFrame]      # waypoints, situations, states of the fold
    tables: dict[str, pl.DataFrame]
    n_waypoints: int
    n_states: int
    forward_mode: str = "change"


def make_fold(split: S.Split, index: int, cluster: dict[str, pl.DataFrame], params: Params,
              n_primitives: int, up: Upstream, extract: dict[str, pl.DataFrame] | None = None,
              warn=lambda msg: None) -> Fold:
    """Refit the prototypes (``params.refit``) and every graph table on the training frames."""
    m = pl.col("map") == split.map
    protos = {k: cluster[k].filter(m) for k in ("waypoints", "situations", "states")}
    train, test = split.train, split.test
    level = params.refit
    if level == "all" and extract is None:
        warn("evaluate: no extract.states to refit situations and states on; refit waypoints only")
        level = "waypoints"
    if level == "all":
        train, test, protos, msgs = refit.refit_all(extract["states"], train, test, up.cluster)
        for msg in msgs:
            warn(f"{split.map}/{split.test_demo[:12]} refit: {msg}")
        train = train.drop_nulls(["waypoint"])
    elif level == "waypoints":
        train, test, protos["waypoints"] = refit.refit_waypoints(train, test, up.cluster)
    n_states = int(protos["states"]["state"].max() or 0) + 1
    gp = up.graph
    tables = {k: pl.from_arrow(v) for k, v in
              build_tables(train.to_arrow(), protos["waypoints"].to_arrow(), alpha=gp.alpha,
                           forward_mode=gp.forward_mode, distances=False,  # the field has its own D
                           n_primitives=n_primitives).items()}
    return Fold(split, index, train, test, protos, tables, protos["waypoints"].height, n_states,
                gp.forward_mode)


# --------------------------------------------------------------------- prediction

def _row(fold: Fold, metric: str, model: str, value: float, steps: int, covered: int,
         unseen: int = 0, nll_seen: float | None = None) -> dict:
    return {"map": fold.split.map, "test_demo": fold.split.test_demo, "metric": metric,
            "model": model, "value": value, "steps": steps, "covered": covered,
            "unseen": unseen, "nll_seen": nll_seen, "split": fold.split.kind}


def _score_rows(fold: Fold, name: str, scores: dict[str, M.Score]) -> list[dict]:
    out = []
    for model, s in scores.items():
        out.append(_row(fold, f"{name}_nll", model, s.nll, s.steps, s.covered, s.unseen,
                        s.nll_seen))
        out.append(_row(fold, f"{name}_top1", model, s.top1, s.steps, s.covered, s.unseen))
    return out


def sequence_scores(train: pl.DataFrame, test: pl.DataFrame, col: str, graph: pl.DataFrame,
                    n_values: int, eps: float) -> dict[str, M.Score]:
    """The graph's P(next | current) against the uniform and frequency baselines."""
    tr, te = M.change_pairs(train, col), M.change_pairs(test, col)
    return {"graph": M.score_conditional(graph, te, n_values, eps),
            "uniform": M.score_conditional(M.uniform_model(tr), te, n_values, eps),
            "frequency": M.score_conditional(
                M.frequency_model(tr, te.get_column("src").to_numpy()), te, n_values, eps)}


def policy_for(fold: Fold, params: Params, n_primitives: int,
               selection: str = "map") -> BayesPolicy:
    t = fold.tables
    states = fold.protos["states"]
    return BayesPolicy.from_tables(t["transitions"], t["forward"], t["action_given_state"],
                                   t["action_given_prev"], t["action_prior"], states,
                                   selection=selection, seed=params.seed,
                                   n_states=fold.n_states, n_primitives=n_primitives)


def prediction_rows(fold: Fold, policy: BayesPolicy, params: Params) -> list[dict]:
    """next_waypoint_*, next_state_* and action_* rows of one fold."""
    t = fold.tables
    edges = t["edges"].select("src", "dst", pl.col("prob").alias("p"))
    trans = t["transitions"].select(pl.col("state").alias("src"),
                                    pl.col("next_state").alias("dst"), pl.col("prob").alias("p"))
    rows = _score_rows(fold, "next_waypoint", sequence_scores(
        fold.train, fold.test, "waypoint", edges, fold.n_waypoints, params.eps))
    rows += _score_rows(fold, "next_state", sequence_scores(
        fold.train, fold.test, "state", trans, fold.n_states, params.eps))
    steps = M.frame_steps(fold.test, mode=fold.forward_mode)
    scores = M.action_scores(M.ActionTables.from_policy(policy), steps, policy.fallback_)
    observed = steps.get_column("action").to_numpy().astype(np.int64)
    k = policy.n_primitives_
    observed = np.where(observed < k, observed, 0)  # a primitive id never trained on: id 0 is wrong
    rows += _score_rows(fold, "action", {m: M.score_rows(sc, observed, params.eps)
                                         for m, sc in scores.items()})
    return rows


# --------------------------------------------------------------------- rollouts

def _rng(params: Params, fold: Fold, *keys: int) -> np.random.Generator:
    return np.random.default_rng([params.seed, fold.index, *keys])


def rollout_rows(fold: Fold, params: Params,
                 n_primitives: int, field: FieldParams = FieldParams()
                 ) -> tuple[list[dict], list[dict], dict]:
    """Table-1 runs of the potential field, the Bayesian policy and a random walk."""
    t = fold.tables
    situations = fold.protos["situations"]
    pickups = R.pickup_pairs(situations) if params.pickups_only else None
    tasks = R.tasks(fold.test, params.max_goals, pickups)[: params.max_tasks]
    spawns = R.spawn_nodes(fold.train, params.n_spawns)
    wp_xyz = np.zeros((fold.n_waypoints, 3))
    wp = fold.protos["waypoints"]
    wp_xyz[wp["waypoint"].to_numpy()] = wp.select("x", "y", "z").to_numpy()
    speeds, overall = R.edge_speeds(fold.train, "waypoint")
    wp_clock = R.Clock(wp_xyz, speeds, overall)
    pf = PotentialField(field).fit(t["edges"], t["nodes"], t["patterns"],
                                          situations.select("situation", "health", "armor"))
    # state-space agents: positions of the state prototypes, clocked like the humans
    st = fold.protos["states"]
    st_xyz = np.zeros((fold.n_states, 3))
    st_xyz[st["state"].to_numpy()] = st.select("x", "y", "z").to_numpy()
    st_feat = np.zeros((fold.n_states, 5))
    st_feat[st["state"].to_numpy()] = st.select("x", "y", "z", "has_weapon", "armor").to_numpy()
    s_speeds, s_overall = R.edge_speeds(fold.train, "state")
    st_clock = R.Clock(st_xyz, s_speeds, s_overall)
    radius = R.goal_radius(t["edges"])
    policy = policy_for(fold, params, n_primitives, params.bayes_selection)
    tr = t["transitions"]

    # a state agent reaches a goal when it is as near as the state prototypes allow
    # (the nearest state's distance) plus half a waypoint edge
    d_goal = np.sqrt(((wp_xyz[:, None, :] - st_xyz[None, st["state"].to_numpy(), :]) ** 2)
                     .sum(-1)).min(axis=1) + radius

    def near_goal(state: int, goal: int) -> bool:
        return bool(np.linalg.norm(st_xyz[state] - wp_xyz[goal]) <= d_goal[goal])

    runs, paths = [], {"potential_field": [], "bayes": [], "random_walk": []}
    for task in tasks:
        # SP 0 is the human's own start (same start, same goals: the time ratio's runs);
        # SP 1-4 are the map's commonest spawn waypoints (the paper's Table 1)
        for rank, spawn in enumerate([task.start_node, *spawns]):
            s0 = (task.start_state if rank == 0 else
                  R.nearest_state(st_feat, wp_xyz[spawn], st_feat[task.start_state, 3:]))
            for code, model in enumerate(("potential_field", "bayes", "random_walk")):
                rng = _rng(params, fold, task.task, rank, code)
                if model == "potential_field":
                    pf.reset()
                    step = R.Flagged(lambda n, s: pf.step(n, s))
                    run = R.run_task(step, spawn, task, wp_clock, limit_s=params.limit_s)
                    start, visited = spawn, run.path
                else:
                    walk = R.random_walk_step(tr["state"].to_numpy(), tr["next_state"].to_numpy(),
                                              rng)
                    step = R.Flagged((lambda n, s, rng=rng: policy.next_state(n, rng))
                                    if model == "bayes" else (lambda n, s: (walk(n, s), False)))
                    run = R.run_task(step, s0, task, st_clock, near_goal, params.limit_s)
                    start = s0
                    visited = R.nearest_nodes(st_xyz[np.asarray(run.path)], wp_xyz).tolist()
                paths[model].append(visited)
                runs.append({"map": fold.split.map, "test_demo": fold.split.test_demo,
                             "model": model, "task": task.task, "spawn": rank,
                             "start": start, "goals": list(task.goals),
                             "goals_reached": run.goals_reached, "solved": run.solved,
                             "time_s": None if np.isnan(run.time_s) else run.time_s,
                             "human_s": task.human_s, "moves": len(run.path) - 1,
                             "flagged": step.flagged,
                             "path": R.collapse(visited).tolist(),
                             "human_path": list(task.human_path)})
    rows = []
    human = R.human_visits(fold.test, fold.n_waypoints)
    for model, visited in paths.items():
        mine = [r for r in runs if r["model"] == model and r["spawn"] > 0]
        solved = [r for r in mine if r["solved"]]
        ratio = [r["time_s"] / r["human_s"] for r in runs if r["model"] == model
                 and r["spawn"] == 0 and r["solved"] and r["human_s"] > 0]
        rows.append(_row(fold, "table1_solved", model,
                         len(solved) / len(mine) if mine else float("nan"), len(mine), len(mine)))
        rows.append(_row(fold, "table1_time_ratio", model,
                         float(np.mean(ratio)) if ratio else float("nan"), len(ratio), len(ratio)))
        v = R.visit_counts(visited, fold.n_waypoints)
        ok = v.sum() > 0 and human.sum() > 0
        rows.append(_row(fold, "visit_jsd", model, M.js_divergence(v, human) if ok
                         else float("nan"), int(v.sum()), int(v.sum())))
    sp = fold.split
    info = {"map": sp.map, "test_demo": sp.test_demo, "split": sp.kind,
            "train_demos": sp.train_demos, "train_frames": sp.train.height,
            "test_frames": sp.test.height, "waypoints": fold.n_waypoints,
            "states": fold.n_states, "tasks": len(tasks), "spawns": spawns}
    return rows, runs, info


# --------------------------------------------------------------------- stage

def evaluate(assignments: pl.DataFrame, cluster: dict[str, pl.DataFrame], params: Params,
             upstream: Upstream, warn=lambda msg: None,
             extract: dict[str, pl.DataFrame] | None = None) -> dict[str, pa.Table]:
    """Every fold of every map: metrics and runs (the stage's pure core)."""
    n_primitives = max(int(assignments["primitive"].max() or 0) + 1, upstream.n_primitives or 0)
    # a frame needs a place and a time; a null state, situation or primitive only takes
    # it out of the metrics that use that column
    a = assignments.drop_nulls(["map", "waypoint", "x", "y", "z", "time_s", "segment"])
    if a.height < assignments.height:
        warn(f"{assignments.height - a.height} assignment rows without a position left out")
    for col in ("state", "situation", "primitive"):
        nulls = a.group_by("demo_id").agg(pl.col(col).is_null().sum().alias("n"),
                                          pl.len().alias("of")).filter(pl.col("n") > 0)
        for demo, n, of in nulls.sort("demo_id").iter_rows():
            warn(f"{demo[:12]}: {n} of {of} frames have no {col}; metrics using it skip them")
    rows, runs, folds, waypoints = [], [], [], []
    folds_iter = S.splits(a, params.min_demos, params.tail_frac, params.min_demo_frames,
                          params.max_folds)
    for i, split in enumerate(folds_iter):
        S.assert_disjoint(split)
        if not split.test.height or split.train.height < 2:
            warn(f"{split.map}/{split.test_demo}: nothing to train or test on, skipped")
            continue
        fold = make_fold(split, i, cluster, params, n_primitives, upstream, extract, warn)
        policy = policy_for(fold, params, n_primitives)
        rows += prediction_rows(fold, policy, params)
        r_rows, r_runs, info = rollout_rows(fold, params, n_primitives, upstream.field)
        rows += r_rows
        runs += r_runs
        folds.append(info)
        waypoints.append(fold.protos["waypoints"].select(
            "map", pl.lit(split.test_demo).alias("test_demo"), pl.col("waypoint").cast(pl.Int32),
            *[pl.col(c).cast(pl.Float32) for c in ("x", "y", "z")]))
    rows += M.pooled_rows(rows, schema.ALL)
    metrics = (pl.DataFrame(rows, schema=M.ROW_SCHEMA).select(M.ROW_SCHEMA.keys())
               .sort("map", "test_demo", "metric", "model"))
    run_schema = pl.from_arrow(schema.RUNS.empty_table()).schema
    runs_df = pl.DataFrame(runs, schema=run_schema) if runs else pl.DataFrame(schema=run_schema)
    fold_schema = pl.from_arrow(schema.FOLDS.empty_table()).schema
    wp_schema = pl.from_arrow(schema.WAYPOINTS.empty_table()).schema
    return {"metrics": metrics.to_arrow(), "runs": runs_df.to_arrow(),
            "folds": pl.DataFrame(folds, schema=fold_schema).to_arrow(),
            "waypoints": (pl.concat(waypoints) if waypoints
                          else pl.DataFrame(schema=wp_schema)).to_arrow()}


def demo_names(ctx) -> dict[str, str]:
    """demo_id -> file name, from ingest's ``demos``."""
    d = pl.from_arrow(ctx.table("ingest", "demos", ["demo_id", "path"]))
    return {i: p.replace("\\", "/").rsplit("/", 1)[-1] for i, p in d.drop_nulls().iter_rows()}


def upstream_of(ctx) -> Upstream:
    """The cluster, graph and model stages' parameters and extract's primitive count."""
    k = ctx.table("extract", "primitives", columns=["primitive"]).num_rows
    return Upstream(ctx.params("cluster"), ctx.params("graph"), ctx.params("model").field_params(), k)


def run(ctx, params: Params) -> dict[str, pa.Table]:
    from stages.evaluation import report

    cluster = {k: pl.from_arrow(ctx.table("cluster", k))
               for k in ("assignments", "waypoints", "situations", "states")}
    up = upstream_of(ctx)
    warnings: list[str] = []

    def warn(msg: str) -> None:
        warnings.append(msg)
        ctx.warn(msg)

    extract = {"states": pl.from_arrow(ctx.table("extract", "states"))}
    out = evaluate(cluster["assignments"], cluster, params, up, warn, extract)
    ctx.write_file("report.md", report.render(out["metrics"], out["runs"], out["folds"],
                                              params, demo_names(ctx), up, warnings))
    return out


STAGE = Stage(name="evaluate", version="5", params=Params, outputs=schema.TABLES,
              upstream=("cluster", "graph", "model", "extract"), run=run,
              files={"report": "report.md"}, view_reads=("world",),
              doc="held-out next-waypoint/state/action likelihood and Table-1 rollouts")
