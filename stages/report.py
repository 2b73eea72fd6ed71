"""``report.md`` of the evaluate stage: every number is read from its tables.

The report is a pure function of the ``metrics`` and ``runs`` tables (and
the assignments, for the demos each fold rests on), so rerunning it on the
same tables gives the same bytes.
"""

from __future__ import annotations

import math

import polars as pl
import pyarrow as pa

from schemas.evaluate import ALL

PREDICTION = (
    ("next_waypoint", ("graph", "uniform", "frequency")),
    ("next_state", ("graph", "uniform", "frequency")),
    ("action", ("eq4", "state_only", "prev_only", "prior")),
)
AGENTS = ("potential_field", "bayes", "random_walk")

NOTES = """\
## What the numbers mean

- **Folds.** Per map, leave one demo out when the map has two or more demos, else the last
  share of every trajectory (`tail`). For each fold the waypoint Neural Gas, the graph tables,
  the potential field and the Bayesian policy are refit on the training frames only; the
  held-out demo is seen only through nearest-prototype assignment. Situation and state
  prototypes are the cluster stage's (fit on all demos without labels).
- **`*_nll`**: mean negative log2-likelihood of what the held-out human did next, in bits per
  step (lower is better). A step of `next_waypoint`/`next_state` is a change of prototype in
  consecutive frames of one trajectory; a step of `action` is a frame with a predecessor
  and a later different state (the subgoal of eq. 4). Every model is mixed with a floor of
  eps over the other values, so an unseen move costs about log2((n-1)/eps) bits, not infinity.
- **`*_top1`**: share of steps where the observed value is the model's most probable one (ties
  of k share 1/k). **steps**: held-out steps each number rests on; **covered**: steps whose
  current prototype had outgoing moves in training (the others back off to uniform).
- **Models.** `graph`: P(next | current) from the training moves (2004 waypoint graph, 2005
  eq. 2). `uniform`: uniform over the training out-neighbours (log2 of the out-degree).
  `frequency`: how often each prototype was entered in training, ignoring the current one.
  `eq4`: P(s'|s,a) P(a|s) P(a|a_prev) / P(a) (2005 eq. 4); `state_only` P(a|s), `prev_only`
  P(a|a_prev), `prior` P(a) are its ablations.
- **Table-1 analogue.** A task is a held-out pickup sequence (the waypoints where the human's
  situation changed, in order, at most `max_goals` of them). Each agent starts from the map's
  four most common training spawn waypoints (SP 1-4) and must reach every goal in order within
  `limit_s` game seconds ("-" otherwise). Time = path length / the humans' median speed on
  each edge. `potential_field` walks the waypoint graph (with its pheromone trail) and gets
  the situation of the next goal; `bayes` walks the state graph by P(s'|s) (roulette wheel)
  and reaches a goal when its state's position is within half a median edge of it; `random_walk`
  walks the same state graph uniformly. `table1_solved`: share of runs solved;
  `table1_time_ratio`: mean bot time / human time over solved runs.
- **`visit_jsd`**: Jensen-Shannon divergence (bits, 0 = same, 1 = disjoint) between the
  waypoints an agent's runs entered and those the held-out humans entered.
"""


def _fmt(v: float | None, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return f"{v:.{digits}f}"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def folds_section(metrics: pl.DataFrame, assignments: pl.DataFrame, map_name: str) -> str:
    """Which demos each fold trains and tests on, with their frame counts."""
    frames = (assignments.filter(pl.col("map") == map_name).group_by("demo_id")
              .agg(pl.len().alias("n"), pl.col("client").n_unique().alias("players"))
              .sort("demo_id"))
    folds = (metrics.filter((pl.col("map") == map_name) & (pl.col("test_demo") != ALL))
             .select("test_demo", "split").unique().sort("test_demo"))
    demos = frames["demo_id"].to_list()
    rows = []
    for test, kind in folds.iter_rows():
        n = frames.filter(pl.col("demo_id") == test)["n"].sum()
        train = [d[:12] for d in demos if d != test] if kind == "leave_one_demo_out" \
            else [f"{test[:12]} (head)"]
        rows.append([f"`{test[:12]}`", kind, str(n), ", ".join(f"`{t}`" for t in train)])
    return _table(["test demo", "split", "frames", "trained on"], rows)


def prediction_section(metrics: pl.DataFrame, map_name: str) -> str:
    """Pooled and per-fold NLL / top-1 with the steps each rests on."""
    m = metrics.filter(pl.col("map") == map_name)
    out = []
    for name, models in PREDICTION:
        rows = []
        for test in [ALL] + sorted(set(m["test_demo"]) - {ALL}):
            cells = [f"`{test[:12]}`"]
            steps = None
            for model in models:
                r = m.filter((pl.col("test_demo") == test) & (pl.col("model") == model))
                nll = r.filter(pl.col("metric") == f"{name}_nll")
                top = r.filter(pl.col("metric") == f"{name}_top1")
                cells.append(f"{_fmt(nll['value'].first() if nll.height else None)} / "
                             f"{_fmt(top['value'].first() if top.height else None)}")
                if nll.height:
                    steps = (int(nll["steps"][0]), int(nll["covered"][0]))
            cells.append(f"{steps[0]} ({steps[1]} covered)" if steps else "0")
            rows.append(cells)
        out.append(f"### {name}: NLL bits/step / top-1\n\n"
                   + _table(["test demo", *models, "steps"], rows))
    return "\n\n".join(out)


def verdict(metrics: pl.DataFrame, map_name: str) -> str:
    """Does the graph beat both baselines on pooled held-out next-waypoint NLL?"""
    m = metrics.filter((pl.col("map") == map_name) & (pl.col("test_demo") == ALL)
                       & (pl.col("metric") == "next_waypoint_nll"))
    v = {r["model"]: r for r in m.iter_rows(named=True)}
    if "graph" not in v:
        return "No held-out next-waypoint steps: nothing to compare."
    g = v["graph"]["value"]
    lines = []
    for base in ("uniform", "frequency"):
        if base not in v:
            continue
        b = v[base]["value"]
        word = "beats" if g < b else "does NOT beat"
        lines.append(f"- the waypoint graph {word} `{base}` on held-out next-waypoint NLL "
                     f"({_fmt(g)} vs {_fmt(b)} bits/step, {v['graph']['steps']} steps).")
    if any(g >= v[b]["value"] for b in ("uniform", "frequency") if b in v):
        cov = v["graph"]["covered"] / max(v["graph"]["steps"], 1)
        lines.append(f"  Why: {cov:.0%} of held-out steps start from a waypoint with training "
                     "moves; moves never seen in training cost the floor, and with few training "
                     "demos a sharp count model pays for them more than a flat baseline.")
    return "\n".join(lines)


def table1_section(runs: pl.DataFrame, metrics: pl.DataFrame, map_name: str) -> str:
    """Per agent: one row per task, SP 1-4 times ('-' = not solved within the limit)."""
    r = runs.filter(pl.col("map") == map_name)
    if not r.height:
        return "No held-out pickup sequences: no Table-1 runs."
    m = metrics.filter((pl.col("map") == map_name) & (pl.col("test_demo") == ALL))
    out = []
    spawns = sorted(r["spawn"].unique().to_list())
    for agent in AGENTS:
        a = r.filter(pl.col("model") == agent).sort("test_demo", "task", "spawn")
        rows = []
        for (demo, task), grp in a.group_by(["test_demo", "task"], maintain_order=True):
            times = {s: t for s, t, ok in grp.select("spawn", "time_s", "solved").iter_rows()}
            goals = grp["goals"][0].to_list()
            rows.append([f"`{demo[:8]}` #{task}", " ".join(map(str, goals)),
                         _fmt(grp["human_s"][0], 2)]
                        + [_fmt(times[s], 2) if times.get(s) is not None else "-"
                           for s in spawns])
        def val(metric: str) -> str:
            x = m.filter((pl.col("metric") == metric) & (pl.col("model") == agent))
            return (f"{_fmt(x['value'][0])} ({x['steps'][0]})" if x.height else "n/a")
        out.append(f"### {agent}\n\nsolved: {val('table1_solved')} runs; time ratio to the "
                   f"human: {val('table1_time_ratio')} solved runs; visit JSD: "
                   f"{val('visit_jsd')} visits\n\n"
                   + _table(["task", "goal waypoints", "human s", *[f"SP {s}" for s in spawns]],
                            rows))
    return "\n\n".join(out)


def render(metrics: pa.Table, runs: pa.Table, assignments: pl.DataFrame, params) -> str:
    """The whole report as Markdown."""
    m, r = pl.from_arrow(metrics), pl.from_arrow(runs)
    parts = ["# Evaluation on held-out demos",
             f"Parameters: `{params!r}`."]
    for map_name in sorted(m["map"].unique().to_list()):
        parts += [f"## Map `{map_name}`", folds_section(m, assignments, map_name),
                  "### Verdict", verdict(m, map_name),
                  prediction_section(m, map_name),
                  "### Table-1 analogue (game seconds to reach all goals in order)",
                  table1_section(r, m, map_name)]
    parts.append(NOTES)
    return "\n\n".join(parts) + "\n"
