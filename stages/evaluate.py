"""The ``evaluate`` stage: do the models imitate the humans, on demos they never saw?

Per map, the demos are dealt into at most ``folds`` groups (group k-fold by
demo; a one-demo map tests the tails of its trajectories,
``stages/evaluation/splits.py``). Each fold refits everything a model learns
on its training demos only -- prototypes, primitives, graph tables, eq. 4's
weights, the potential field (``stages/evaluation/fold.py``) -- and scores
the held-out demos:

* prediction, per step with a bootstrap interval over held-out segments: the
  next waypoint and state (the smoothed graph and its second order against the
  ``kernel``, ``frequency`` and ``uniform`` baselines), the primitive per frame
  and per change (eq. 4, paper and fitted weights, against its factors); and what
  a user would fit instead (``ppm``, ``bc``, ``bc_action``) beside the Lempel-Ziv
  floor of the held-out sequences (``entropy_rate``, ``stages/evaluation/next_move.py``);
* Table 1 as the 2004 paper ran it (``paper``): each demonstrated pickup task by a bot
  fitted on that task's demonstrations alone, from SP 1-4 (``stages/evaluation/paper.py``);
* Table 1 on held-out players (``held_out``): the held-out demos' item pickup sequences run by
  five agents on the same graph (``potential_field``, ``bayes`` executing eq. 4,
  ``random_walk``, ``pheromone_only``, ``shortest_path``) from the human's own
  start and from SP 1-4, the spawn points found in the training data (or the
  map file's, when ``--maps`` has it);
* humanness of the paths, and learning curves on growing training subsets.

Only living players' frames are learned from and scored. Folds run through
the executor (``ctx.map``), the costliest first (``_cost``). Hyperparameters come from the training demos
only (the graph stage's smoothing is fitted inside each fold). Outputs are the
tables of ``schemas/evaluate.py`` and ``report.md``.

Cost: at most ``folds`` folds per map, each refit bounded like cluster
(``max_fit_rows``) plus O(N log N) assignments and table builds (ppm's counts
among them; bc and bc_action fit on capped samples), scoring linear in held-out
frames (the LZ estimate quadratic in the longest held-out trajectory's changes), Table 1 bounded by ``max_tasks`` x 5 starts x 5 agents x
``limit_s``; the learning curve adds at most 7 points whose subsets sum to
about one fold's training set. So linear in N (up to log factors) with a
constant number of folds; jobs carry table handles, not rows, so the stage
process holds none and each worker one map.
"""

from __future__ import annotations

from dataclasses import dataclass

import polars as pl
import pyarrow as pa

from pipeline.stage import Stage
from schemas import evaluate as schema

from .evaluation import freeplay as FP
from .evaluation import metrics as M
from .evaluation import paper
from .evaluation import splits as S
from .evaluation import fold as F
from .evaluation.fold import FoldJob, run_fold
from .evaluation.predict import Upstream
from .evaluation.report import merge_warnings
from .evaluation.sources import map_sources
from .learn.frames import table as _table

FORWARD_MODELS = ("graph", "ppm", "bc")  # the bayes agent's P(s'|s): ``Params.bayes_forward``


@dataclass(frozen=True)
class Params:
    """``folds``: at most this many demo groups per map (group k-fold; 2 demos give
    leave-one-demo-out); a map needs ``min_demos`` demos of ``min_demo_frames``
    frames (600 = a minute) for demo folds, else its trajectories' last
    ``tail_frac`` are tested. ``max_goals`` pickups per task, at most
    ``max_tasks`` tasks per map (a seeded sample, spread over its folds; the
    paper's Table 1 had 20) from the human's start and
    ``n_spawns`` spawn points, ``limit_s`` per run; ``bootstrap`` replicates
    per interval; ``paper_protocol``: also Table 1 as the 2004 paper ran it, one bot per
    demonstrated task (``stages/evaluation/paper.py``), at most ``max_tasks`` per map;
    ``free_play``: every agent also walks with no goal from the held-out segments' starts, and
    its pickups are compared with the humans' (``stages/evaluation/freeplay.py``);
    ``learning_curve``: one fold per map retrained on 1, 2, 4, ...
    training demos; ``bayes_forward``: where the held-out Table 1's ``bayes`` agent takes
    its next desired state from, ``graph`` (the paper's P(s'|s)) or the state nearest the
    next waypoint drawn from the fold's ``ppm`` or ``bc``."""

    seed: int = 0
    folds: int = 5
    min_demos: int = 2
    min_demo_frames: int = 600
    tail_frac: float = 0.2
    eps: float = 1e-3
    max_goals: int = 3
    n_spawns: int = 4
    limit_s: float = 120.0
    max_tasks: int = 40
    bootstrap: int = 1000
    learning_curve: bool = True
    paper_protocol: bool = True
    free_play: bool = True
    bc_action: bool = True
    bayes_forward: str = "graph"

    def __post_init__(self) -> None:
        if self.bayes_forward not in FORWARD_MODELS:
            raise ValueError(f"evaluate.bayes_forward must be one of {FORWARD_MODELS}, "
                             f"not {self.bayes_forward!r}")


def jobs(ctx, params: Params, up: Upstream) -> tuple[list[FoldJob], list[float]]:
    """One job per fold: its plan entry and where its map's rows are (each worker
    reads its own map and cuts its own split, so the stage process holds no rows);
    and each one's expected cost (``_cost``)."""
    a = pl.from_arrow(ctx.table("cluster", "assignments", ["demo_id", *F.PLACED])).drop_nulls(F.PLACED)
    plan = S.plan(a, params.min_demos, params.min_demo_frames, params.folds, params.seed)
    frames = dict(a.group_by("demo_id").agg(pl.len()).iter_rows())
    demos = {m: set(d) for m, d in a.group_by("map").agg(pl.col("demo_id").unique()).iter_rows()}
    del a
    sources = map_sources(ctx, {m: demos[m] for m in {e[0] for e in plan}},
                          {m: sum(1 for e in plan if e[0] == m) for m in demos})
    curve: dict[str, tuple[int, int]] = {}
    if params.learning_curve:  # per map, the fold with the most held-out frames and 2+ training demos
        for i, (m, _fold, test_demos, kind) in enumerate(plan):
            n_test = sum(frames[d] for d in test_demos)
            n_train = len(demos[m]) - (len(test_demos) if kind == S.FOLDS else 0)
            if n_train >= 2 and (m not in curve or n_test > curve[m][1]):
                curve[m] = (i, n_test)
    chosen = {i for i, _ in curve.values()}
    picks = {d: n for s in sources.values()
             for d, n in s.pickups.group_by("demo_id").agg(pl.len()).iter_rows()}
    work = [FoldJob(entry, sources[entry[0]], params, up, i in chosen) for i, entry in enumerate(plan)]
    cost = [_cost(w, frames, demos[w.entry[0]], picks) for w in work]
    if params.paper_protocol:
        for m, source in sources.items():
            work.append(paper.PaperJob(source, params, up))
            shown = sum(picks.get(d, 0) for d in demos[m])
            tasks = min(-(-shown // params.max_goals), params.max_tasks or shown)
            cost.append(sum(frames[d] for d in demos[m]) + RUN_FRAMES * tasks * params.n_spawns * 5)
    return work, cost


#: one Table-1 run costs about as much as refitting a fold on this many training frames
#: (measured on the shared corpus: ~16 ms a run, ~0.25 ms a training frame)
RUN_FRAMES = 64


def _cost(job: FoldJob, frames: dict[str, int], map_demos: set[str], picks: dict[str, int]) -> float:
    """A fold's expected work, in training frames: its refit, its learning curve (subsets
    that add up to about one more refit) and its Table-1 runs (tasks of ``max_goals``
    pickups of the held-out demos, at most the map's share of ``max_tasks``, each run
    from 1 + ``n_spawns`` starts by 5 agents)."""
    _map, _fold, test_demos, kind = job.entry
    p = job.params
    if kind == S.FOLDS:
        train = sum(frames[d] for d in map_demos - set(test_demos))
        held = sum(picks.get(d, 0) for d in test_demos)
    else:  # the tails of every trajectory are held out
        train = (1 - p.tail_frac) * sum(frames[d] for d in map_demos)
        held = p.tail_frac * sum(picks.get(d, 0) for d in test_demos)
    tasks = min(-(-held // p.max_goals), -(-p.max_tasks // max(job.source.folds, 1)))
    return train * (2 if job.with_curve else 1) + RUN_FRAMES * tasks * (1 + p.n_spawns) * 5


def _in_order(ctx, work: list[FoldJob | paper.PaperJob], cost: list[float]) -> list:
    """``ctx.map`` over the folds, the costliest first (so that none of them starts
    last and runs alone); results come back in plan order."""
    order = sorted(range(len(work)), key=lambda i: -cost[i])
    out = [None] * len(work)
    for i, r in zip(order, ctx.map(paper.run_job, [work[i] for i in order])):
        out[i] = r
    return out


def tables(results: list, params: Params) -> tuple[dict[str, pa.Table], list[str]]:
    """The stage's tables from its folds and paper protocols, and the warnings, one line per cause."""
    papers = [r for r in results if isinstance(r, paper.PaperResult)]
    results = [r for r in results if not isinstance(r, paper.PaperResult)]
    splits = {r.map: r.info.get("split", "") for r in results}
    sums = pl.concat([s for r in results for s in r.sums], how="diagonal") if results else None
    rows, comparisons = (M.prediction_rows(sums, splits, params.bootstrap, params.seed)
                         if sums is not None and sums.height else ([], []))
    held = [{**x, "protocol": paper.HELD_OUT, "in_sample": False} for r in results for x in r.runs]
    runs = pl.DataFrame(held + [x for r in papers for x in r.runs], infer_schema_length=None) \
        if held or any(r.runs for r in papers) else pl.DataFrame()
    visits = {(r.map, r.test_demo): r.visits for r in results if r.visits}
    free: dict[str, list] = {}
    for r in results:
        if r.free:
            free.setdefault(r.map, []).append(r.free)
    for m, folds in free.items():
        rows += FP.rows(m, folds, params.bootstrap, params.seed, splits.get(m, ""))
    if runs.height:
        rows += M.table1_rows(runs, visits, splits, params.bootstrap, params.seed)
        rows += M.table1_rows(runs, {}, splits, params.bootstrap, params.seed, paper.PROTOCOL)
    human, agents = {}, {}
    for r in results:
        h = human.setdefault(r.map, {k: [] for k in r.human_samples})
        for k, v in r.human_samples.items():
            h[k] += v
        for a, samples in r.agent_samples.items():
            dst = agents.setdefault(r.map, {}).setdefault(a, {k: [] for k in samples})
            for k, v in samples.items():
                dst[k] += v
    metrics = _table(rows, schema.METRICS)
    metrics = pl.from_arrow(metrics).sort("map", "test_demo", "metric", "model").to_arrow()
    out = {"metrics": metrics, "comparisons": _table(comparisons, schema.COMPARISONS),
           "runs": _table(runs.to_dicts() if runs.height else [], schema.RUNS),
           "spawns": _table([x for r in results + papers for x in r.spawns], schema.SPAWNS),
           "folds": _table([r.info for r in results], schema.FOLDS),
           "waypoints": (pl.concat([r.waypoints for r in results]
                                   + [r.waypoints for r in papers if r.waypoints is not None])
                         .to_arrow().cast(schema.WAYPOINTS)
                         if results or papers else schema.WAYPOINTS.empty_table()),
           "learning_curve": _table([x for r in results for x in r.curve], schema.LEARNING_CURVE),
           "humanness": _table(M.humanness_rows(human, agents), schema.HUMANNESS),
           "potentials": (pl.concat([r.potentials for r in papers if r.potentials is not None]
                                    + [pl.DataFrame(schema=paper.POTENTIALS)])
                          .to_arrow().cast(schema.POTENTIALS))}
    return out, merge_warnings([w for r in results + papers for w in r.warnings])


def demo_names(ctx) -> dict[str, str]:
    """demo_id -> file name, from ingest's ``demos``."""
    d = pl.from_arrow(ctx.table("ingest", "demos", ["demo_id", "path"]))
    return {i: p.replace("\\", "/").rsplit("/", 1)[-1] for i, p in d.drop_nulls().iter_rows()}


def upstream_of(ctx) -> Upstream:
    return Upstream(ctx.params("cluster"), ctx.params("graph"), ctx.params("model"),
                    ctx.params("extract"))


def run(ctx, params: Params) -> dict[str, pa.Table]:
    from stages.evaluation import report

    up = upstream_of(ctx)
    results = []
    for r in _in_order(ctx, *jobs(ctx, params, up)):
        if isinstance(r, str):  # a fold with nothing to train or test on
            ctx.warn(r)
        else:
            results.append(r)
    out, warnings = tables(results, params)
    for w in warnings:
        ctx.warn(w)
    ctx.write_file("report.md", report.render(out, params, demo_names(ctx), up, warnings))
    return out


# 16: bc's walks to items skip the spots the player emptied itself, bc_action scored in eq. 4's pass (the same bits to 1e-15), ppm's discounts by the analytic gradient; 15: folds.bayes_forward (which P(s'|s) made the bayes rows; a fold without the asked model
# falls back to graph), in the Table-1 header; 14: bayes_forward (the bayes agent's P(s'|s) from ppm or bc), the report says where a bot
# finds the recommended next-waypoint model; 13: bc_action on by default (the fold's k-means on one thread: the same bits in any process),
# the ablation bc_no_situation; 12: ppm, bc, bc_action and entropy_rate, their comparisons with graph2 and the floor;
# 11: the fields of the failed paper tasks (potentials); 10: the paper protocol (runs.protocol),
# free play, the field's local trail and one-edge floor
STAGE = Stage(name="evaluate", version="16", params=Params, outputs=schema.TABLES,
              upstream=("cluster", "graph", "model", "extract", "world"), run=run,
              files={"report": "report.md"}, view_reads=(),
              doc="held-out prediction with intervals, Table-1 runs of five agents, learning curves")
