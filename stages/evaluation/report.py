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

- **Folds.** Per map, leave one demo out when the map has two or more demos of at least
  `min_demo_frames` frames, else, per demo, the last `tail_frac` of each of its trajectories
  (`tail`; its head and the map's other demos train); at most `max_folds` demos per map, the
  longest, are held out. For each fold everything a model learns
  is refit on the training frames only (`refit`): with `all`, the cluster stage's Neural Gas
  waypoints, situations and states, then the graph tables, the potential field and the
  Bayesian policy; the held-out demo is seen only through nearest-prototype assignment. The
  movement primitives (k-means over actions) are the extract stage's, fit on all demos.
- **`*_nll`**: mean negative log2-likelihood of what the held-out human did next, in bits per
  step (lower is better). A step of `next_waypoint`/`next_state` is a change of prototype in
  consecutive frames of one trajectory; a step of `action` is a frame with a predecessor
  and a later different state (the subgoal of eq. 4). Every model is mixed with a floor of
  eps over the other values, so an unseen move costs about log2((n-1)/eps) bits, not infinity.
- **`*_top1`**: share of steps where the observed value is the model's most probable one (ties
  of k share 1/k). **steps**: held-out steps each number rests on; **covered**: steps whose
  current prototype had outgoing moves in training (the others back off to uniform);
  **unseen**: covered steps whose move never occurred in training.
- **Models.** `graph`: P(next | current) from the training moves (2004 waypoint graph, 2005
  eq. 2). `uniform`: uniform over the training out-neighbours (log2 of the out-degree).
  `frequency`: how often each prototype was entered in training, ignoring the current one.
  `eq4`: P(s'|s,a) P(a|s) P(a|a_prev) / P(a) (2005 eq. 4); `state_only` P(a|s), `prev_only`
  P(a|a_prev), `prior` P(a) are its ablations.
- **Table-1 analogue.** A task is a held-out pickup sequence (the waypoints where the human's
  situation changed to one holding a new item or more armor or health, in order, at most
  `max_goals` of them). Each agent starts from the map's
  four most common training spawn waypoints (SP 1-4), and from the human's own start of the
  task ("human start"), and must reach every goal in order within `limit_s` game seconds
  ("-" otherwise). Time = path length / the humans' median speed on
  each edge. `potential_field` walks the waypoint graph (with its pheromone trail) and gets
  the situation of the next goal; `bayes` walks the state graph by P(s'|s) (roulette wheel)
  and reaches a goal when its state's position is as near to it as the nearest state
  prototype's plus half a median waypoint edge; `random_walk` walks the same state graph
  uniformly, judged the same way. `table1_solved`: share of SP 1-4 runs solved;
  `table1_time_ratio`: mean bot time / human time over the solved runs from the human's start
  (same start, same goals; the median is shown beside it, as a few near-instant human pickups
  make the mean large).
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


def folds_section(folds: pl.DataFrame, map_name: str, name) -> str:
    """Which demos each fold trains and tests on, with their frame counts."""
    rows = []
    for r in folds.filter(pl.col("map") == map_name).sort("test_demo").iter_rows(named=True):
        train = ", ".join(f"`{name(d)}`" + (" (head)" if d == r["test_demo"] else "")
                          for d in r["train_demos"])
        tail = " (tail)" if r["split"] == "tail" else ""
        rows.append([f"`{name(r['test_demo'])}`{tail}", r["split"], str(r["test_frames"]),
                     train, str(r["train_frames"]), str(r["waypoints"]), str(r["states"]),
                     str(r["tasks"]), " ".join(map(str, r["spawns"]))])
    return _table(["test demo", "split", "test frames", "trained on", "train frames",
                   "waypoints", "states", "tasks", "spawn waypoints"], rows)


def prediction_section(metrics: pl.DataFrame, map_name: str, name) -> str:
    """Pooled and per-fold NLL / top-1 with the steps each rests on."""
    m = metrics.filter(pl.col("map") == map_name)
    out = []
    for kind, models in PREDICTION:
        rows = []
        for test in [ALL] + sorted(set(m["test_demo"]) - {ALL}):
            cells = [f"`{name(test)}`"]
            steps = None
            for model in models:
                r = m.filter((pl.col("test_demo") == test) & (pl.col("model") == model))
                nll = r.filter(pl.col("metric") == f"{kind}_nll")
                top = r.filter(pl.col("metric") == f"{kind}_top1")
                cells.append(f"{_fmt(nll['value'].first() if nll.height else None)} / "
                             f"{_fmt(top['value'].first() if top.height else None)}")
                if nll.height and model == models[0]:
                    steps = (int(nll["steps"][0]), int(nll["covered"][0]), int(nll["unseen"][0]))
            cells.append(f"{steps[0]} ({steps[1]} covered, {steps[2]} unseen)" if steps else "0")
            rows.append(cells)
        out.append(f"### {kind}: NLL bits/step / top-1\n\n"
                   + _table(["test demo", *models, "steps"], rows))
    return "\n\n".join(out)


def _pooled(metrics: pl.DataFrame, map_name: str, metric: str) -> dict[str, dict]:
    m = metrics.filter((pl.col("map") == map_name) & (pl.col("test_demo") == ALL)
                       & (pl.col("metric") == metric))
    return {r["model"]: r for r in m.iter_rows(named=True)}


def verdict(metrics: pl.DataFrame, map_name: str) -> str:
    """Does each model beat its baselines on pooled held-out NLL? Says why where not."""
    lines = []
    for name, (model, *bases) in PREDICTION:
        v = _pooled(metrics, map_name, f"{name}_nll")
        if model not in v:
            lines.append(f"- `{name}`: no held-out steps, nothing to compare.")
            continue
        g = v[model]
        for base in bases:
            if base not in v:
                continue
            b = v[base]
            word = "beats" if g["value"] < b["value"] else "does NOT beat"
            lines.append(f"- `{name}`: `{model}` {word} `{base}` "
                         f"({_fmt(g['value'])} vs {_fmt(b['value'])} bits/step, "
                         f"{g['steps']} held-out steps).")
            if g["value"] >= b["value"]:
                lines.append("  " + why(name, g, b))
    solved = _pooled(metrics, map_name, "table1_solved")
    jsd = _pooled(metrics, map_name, "visit_jsd")
    base = "random_walk"
    for agent in ("potential_field", "bayes"):
        if agent in solved and base in solved:
            a, b = solved[agent], solved[base]
            word = "more" if a["value"] > b["value"] else "NOT more"
            lines.append(f"- Table 1: `{agent}` solves {word} SP 1-4 runs than `{base}` "
                         f"({_fmt(a['value'])} vs {_fmt(b['value'])} of {a['steps']} runs).")
        if agent in jsd and base in jsd:
            a, b = jsd[agent], jsd[base]
            word = "closer to" if a["value"] < b["value"] else "NOT closer to"
            lines.append(f"- visits: `{agent}` is {word} the humans' waypoint visits than "
                         f"`{base}` (JSD {_fmt(a['value'])} vs {_fmt(b['value'])} bits).")
    return "\n".join(lines)


def why(name: str, g: dict, b: dict) -> str:
    """The measured reason a model loses to a baseline: which of three effects it is.

    (1) coverage: steps whose conditioning value the model never saw in training
    back off to uniform; (2) unseen moves pay the floor; (3) on the steps both
    saw, the model's learned probabilities may simply fit worse.
    """
    steps = max(int(g["steps"]), 1)
    gm, bm = f"`{g['model']}`", f"`{b['model']}`"
    parts = [f"Why ({steps} held-out steps):"]
    if int(g["covered"]) < int(b["covered"]):
        parts.append(f"{gm} has training data for the current prototype on only "
                     f"{g['covered']} steps ({bm}: {b['covered']}); on the rest it backs off "
                     "to uniform, because the training demos never visited those prototypes "
                     "with the values it conditions on.")
    if int(g["unseen"]) > int(b["unseen"]):
        parts.append(f"{g['unseen']} held-out moves were never seen by {gm} in training "
                     f"({bm}: {b['unseen']}), each paying the floor of ~log2(n/eps) bits.")
    elif int(g["unseen"]):
        parts.append(f"{g['unseen']} held-out moves were never seen in training by either "
                     "model; they cost both the same floor.")
    gs, bs = g.get("nll_seen"), b.get("nll_seen")
    if gs is not None and bs is not None and not (math.isnan(gs) or math.isnan(bs)) and gs >= bs:
        who = ("the training demos' players chose differently at the same places than the "
               "held-out player (leave-one-demo-out tests on another player)"
               if g.get("split") == "leave_one_demo_out" else
               "the held-out tails chose differently at the same places than the heads the "
               "model was trained on")
        parts.append(f"On the moves it had seen, {gm} averages {_fmt(gs)} bits vs {_fmt(bs)} "
                     f"for {bm}: {who}, so probabilities learned from them are confidently "
                     "wrong where a flatter guess is not.")
    if name == "action" and len(parts) > 1:
        parts.append("Eq. 4 multiplies P(s'|s,a), P(a|s) and P(a|a_prev)/P(a), all estimated "
                     "from the same training frames; with few frames per state the first two "
                     "add noise to the frame-to-frame persistence P(a|a_prev) captures alone.")
    return " ".join(parts)


def _median_ratio(runs: pl.DataFrame) -> str:
    r = runs.filter((pl.col("spawn") == 0) & pl.col("solved") & (pl.col("human_s") > 0))
    return _fmt((r["time_s"] / r["human_s"]).median()) if r.height else "n/a"


def table1_section(runs: pl.DataFrame, metrics: pl.DataFrame, map_name: str, name) -> str:
    """Per agent: one row per task, SP 1-4 times ('-' = not solved within the limit)."""
    r = runs.filter(pl.col("map") == map_name)
    if not r.height:
        return "No held-out pickup sequences: no Table-1 runs."
    m = metrics.filter((pl.col("map") == map_name) & (pl.col("test_demo") == ALL))
    out = []
    spawns = sorted(r["spawn"].unique().to_list())
    label = {0: "human start"} | {s: f"SP {s}" for s in spawns if s}
    for agent in AGENTS:
        a = r.filter(pl.col("model") == agent).sort("test_demo", "task", "spawn")
        rows = []
        for (demo, task), grp in a.group_by(["test_demo", "task"], maintain_order=True):
            times = {s: t for s, t, ok in grp.select("spawn", "time_s", "solved").iter_rows()}
            goals = grp["goals"][0].to_list()
            rows.append([f"`{name(demo)}` #{task}", " ".join(map(str, goals)),
                         _fmt(grp["human_s"][0], 2)]
                        + [_fmt(times[s], 2) if times.get(s) is not None else "-"
                           for s in spawns])
        def val(metric: str) -> str:
            x = m.filter((pl.col("metric") == metric) & (pl.col("model") == agent))
            return (f"{_fmt(x['value'][0])} ({x['steps'][0]})" if x.height else "n/a")
        moves = int(a["moves"].sum())
        flagged = int(a["flagged"].sum()) if "flagged" in a.columns else 0
        share = f"{flagged / moves:.0%}" if moves else "n/a"
        out.append(f"### {agent}\n\nsolved: {val('table1_solved')} SP 1-4 runs; time ratio to "
                   f"the human: {val('table1_time_ratio')} solved runs from the human's start "
                   f"(median {_median_ratio(a)}); visit JSD: "
                   f"{val('visit_jsd')} visits; fallback moves: {flagged} of {moves} "
                   f"({share}; a situation the field was never trained on, or a state "
                   "without observed successors)\n\n"
                   + _table(["task", "goal waypoints", "human s", *[label[s] for s in spawns]],
                            rows))
    return "\n\n".join(out)


def render(metrics: pa.Table, runs: pa.Table, folds: pa.Table, params,
           names: dict[str, str] | None = None, upstream=None,
           warnings: list[str] | None = None) -> str:
    """The whole report as Markdown; ``names`` maps demo ids to file names."""
    m, r, f = pl.from_arrow(metrics), pl.from_arrow(runs), pl.from_arrow(folds)
    names = names or {}

    def name(demo_id: str) -> str:
        return names.get(demo_id, demo_id if len(demo_id) <= 24 else demo_id[:12])

    parts = ["# Evaluation on held-out demos", f"Parameters: `{params!r}`."]
    if upstream is not None:
        parts.append(f"Refit per fold with the cluster stage's waypoint rule from "
                     f"`{upstream.cluster!r}`, the graph stage's `{upstream.graph!r}` and the "
                     f"model stage's `{upstream.field!r}`.")
    if warnings:
        parts.append("Warnings:\n\n" + "\n".join(f"- {w}" for w in warnings))
    for map_name in sorted(m["map"].unique().to_list()):
        parts += [f"## Map `{map_name}`", "### Folds", folds_section(f, map_name, name),
                  "### Verdict", verdict(m, map_name),
                  prediction_section(m, map_name, name),
                  "### Table-1 analogue (game seconds to reach all goals in order)",
                  table1_section(r, m, map_name, name)]
    parts.append(NOTES)
    return "\n\n".join(parts) + "\n"
