"""``report.md`` of the evaluate stage: every number is read from its tables.

Per map: one verdict table (each learned model against each baseline, with
paired intervals), Table 1 in the paper's form (tasks as rows, SP 1-4 as
columns), a line per agent, humanness and the learning curve; the definitions
once, folded; warnings one line per cause. A pure function of the tables, so
the same tables give the same bytes.
"""

from __future__ import annotations

import math
import re
from collections import defaultdict

import polars as pl

from schemas.evaluate import AGENTS, ALL

from .metrics import ABLATIONS, BASELINES, LEARNED, REFERENCES

NOTES = """\
<details><summary>How to read this report</summary>

- **Folds.** A map's demos are dealt into at most `folds` groups; each group is held out
  in turn and everything a model learns is refit on the other demos only: the Neural Gas
  prototypes, the movement primitives (the action vocabulary), the graph tables with their
  smoothing, eq. 4's fitted weights (on an inner split of the training demos) and the
  potential field. A map with a single demo tests the last `tail_frac` of its trajectories.
  Only living players' frames are learned from and scored.
- **`*_nll`** is the mean negative log2-likelihood of what the held-out human did next, in
  bits per step (lower is better); **`*_top1`** the share of steps the model's most probable
  value was right. A step of `next_waypoint`/`next_state` is a change of prototype; of
  `action` a frame (with a later different state, the subgoal of eq. 4); of `action_change`
  a frame whose primitive differs from the previous one. Every probability is mixed with a
  floor, so a move outside a model's support costs about log2((n-1)/eps) bits.
- **Intervals** are 95% bootstrap percentiles over held-out segments (whole trajectories,
  not steps). A verdict compares two models on the same resampled segments: **better** or
  **worse** when the interval of the difference excludes 0, else **within noise**. A map
  whose held-out frames form one segment (a short tail) has nothing to resample: its rows
  have no interval and its differences no verdict (`no interval`).
- **Models.** `graph`: counts of the training moves backed off to the geometric kernel
  (Dirichlet, its strength chosen by leave-one-demo-out on the training demos); `graph2`: by
  the previous waypoint too. `kernel`: exp(-d/tau) over the waypoints within a step's reach
  (tau fitted on training moves); `frequency`: how often players are at each of them;
  `uniform`: all alike. `eq4`: P(s'|s,a) P(a|s) P(a|a_prev) / P(a) from the smoothed
  factors; `eq4_fit`: the same with fitted log-linear weights; `state_only`, `prev_only`,
  `prior`: its factors alone. What a user would fit instead: `ppm`, a variable-order Markov
  model of the last 1-4 waypoints (modified Kneser-Ney discounts and a strength per order,
  backed off to the kernel; order and parameters chosen on inner folds of the training demos); `bc`, a
  conditional logit over the kernel's candidates (features: ppm's cross-fitted log-probability,
  distance, turn, going back, visits of the current life, and how far each move shortens the
  walk to health, armor, ammo and weapons not held, weighted by the need; time since the last
  pickup); `bc_no_situation`, an ablation: `bc` fitted without the situation features (health,
  armor, inventory, pickups), so `bc` against it is what the situation adds. `entropy_rate` is **not a model**: the Lempel-Ziv estimate of each held-out
  trajectory's waypoint-change sequence, per step its trajectory's rate (top-1: Fano's largest
  predictability). It is an *estimate* of the floor from the held-out sequence alone, biased
  upward on short sequences, not a bound a model must respect: models trained on other demos
  can go below it. `bc_action`: a conditional logit over the primitives per frame, on eq. 4's
  four log factors (from inner folds of the training demos) plus persistence (same primitive,
  closeness to the previous one's centroid), the primitive's own speeds and the situation
  (forward speed x the weapon of interest, sideways speed and turn rate x the need for
  health); `eq4_fit` is its special case.
- **Table 1.** A task is a held-out pickup sequence (1-3 items, from the demo's pickup
  events). Each agent walks the fold's waypoint graph from the human's own start (SP 0) and
  from SP 1-4 and must take the items in order within `limit_s` game seconds ("-"); passing
  any item picks it up and changes its situation. Time = path length / the humans' median
  speed per edge. `potential_field`: the 2004 field and trail; `pheromone_only`: the trail
  alone; `random_walk`; `shortest_path`: Dijkstra, which knows the goals (the efficiency
  reference); `bayes`: the 2005 policy executed (subgoal, primitive by eq. 4, its motion).
  `table1_solved` is over SP 1-4 runs, `table1_time_ratio` agent/human time over solved
  SP 0 runs, `visit_jsd` the divergence of the waypoints entered by agents and humans.
  Resampling tasks inflates a divergence, so its interval is the basic bootstrap one, centred
  on the bias-corrected value: it can lie below the plug-in value shown, by about the bias.
- **Humanness**: Kolmogorov-Smirnov distance (0 = same) between agents' SP 0 paths and the
  humans' walks of the same tasks: path length, revisit rate, turn angle at junctions.
</details>
"""


_NUMBER = re.compile(r"(?<![\w.])\d+(?:\.\d+)?(?![\w.])")  # not the 1 of q2dm1


def merge_warnings(warnings: list[str]) -> list[str]:
    """One line per cause: messages that differ only in their numbers (one per fold) merge,
    each number shown as its range, with the count of messages."""
    groups: dict[str, list[str]] = defaultdict(list)
    for w in warnings:
        groups[_NUMBER.sub("#", w)].append(w)
    out = []
    for _, ws in sorted(groups.items()):
        if len(ws) == 1:
            out.append(ws[0])
            continue
        columns = iter(zip(*([float(x) for x in _NUMBER.findall(w)] for w in ws)))
        out.append(_NUMBER.sub(lambda _: _span(next(columns)), ws[0]) + f" (x{len(ws)})")
    return out


def _span(values: tuple[float, ...]) -> str:
    lo, hi = min(values), max(values)
    g = (lambda v: f"{v:g}") if any(v != int(v) for v in values) else (lambda v: str(int(v)))
    return g(lo) if lo == hi else f"{g(lo)}-{g(hi)}"


def _f(v, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return f"{v:.{digits}f}"


def _ci(row: dict, digits: int = 2, without: str | None = None) -> str:
    """value [ci_low, ci_high]; ``without`` says why where a finite value has no interval."""
    if without and _finite(row["value"]) and not _finite(row["ci_low"]):
        return f"{_f(row['value'], digits)} ({without})"
    return f"{_f(row['value'], digits)} [{_f(row['ci_low'], digits)}, {_f(row['ci_high'], digits)}]"


def _finite(v) -> bool:
    return v is not None and math.isfinite(v)


def _verdict_cell(c: dict) -> str:
    if not _finite(c["ci_low"]):
        return f"{c['diff']:+.2f}, no interval"
    return f"{c['verdict']} {c['diff']:+.2f} [{c['ci_low']:+.2f}, {c['ci_high']:+.2f}]"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def verdict_section(metrics: pl.DataFrame, comparisons: pl.DataFrame, m: str) -> str:
    pooled = metrics.filter((pl.col("map") == m) & (pl.col("test_demo") == ALL))
    value = {(r["metric"], r["model"]): r for r in pooled.iter_rows(named=True)}
    comp = {(r["metric"], r["model"], r["baseline"]): r
            for r in comparisons.filter(pl.col("map") == m).iter_rows(named=True)}
    rows = []
    for family, learned in LEARNED.items():
        metric = f"{family}_nll"
        floor = tuple(r for r in REFERENCES.get(family, ()) if r not in learned)
        ablated = tuple(b for bs in ABLATIONS.get(family, {}).values() for b in bs)
        for model in learned + BASELINES[family] + floor + ablated:
            row = value.get((metric, model))
            if row is None:
                continue
            cells = [metric if model == learned[0] else "", model, _ci(row, without="one segment"),
                     str(row["steps"])]
            for base in ("kernel", "frequency", "uniform", "prior", "prev_only", "state_only",
                         "graph2", "entropy_rate", "eq4_fit", "bc_no_situation"):
                c = comp.get((metric, model, base))
                cells.append("" if c is None else _verdict_cell(c))
            rows.append(cells)
    if not rows:
        return "No held-out steps to score.\n"
    header = ["metric", "model", "bits/step [95% CI]", "steps", "vs kernel", "vs frequency",
              "vs uniform", "vs prior", "vs prev_only", "vs state_only", "vs graph2",
              "vs entropy_rate", "vs eq4_fit", "vs bc_no_situation"]
    keep = [i for i in range(len(header)) if i < 4 or any(r[i] for r in rows)]
    return _table([header[i] for i in keep], [[r[i] for i in keep] for r in rows]) + "\n"


def recommendation(metrics: pl.DataFrame, comparisons: pl.DataFrame, m: str) -> str:
    """The next-waypoint model we recommend on map ``m``: the learned one with the lowest pooled
    bits where the paired interval says it beats ``graph2``, else ``graph2`` (the papers' own,
    and simpler); and the lowest one's gap to the estimated floor."""
    nll = metrics.filter((pl.col("map") == m) & (pl.col("test_demo") == ALL)
                         & (pl.col("metric") == "next_waypoint_nll"))
    value = {r["model"]: r for r in nll.iter_rows(named=True)}
    learned = [x for x in LEARNED["next_waypoint"] if x in value and _finite(value[x]["value"])]
    if not learned:
        return ""
    best = min(learned, key=lambda x: value[x]["value"])
    comp = {(r["model"], r["baseline"]): r for r in comparisons.filter(
        (pl.col("map") == m) & (pl.col("metric") == "next_waypoint_nll")).iter_rows(named=True)}
    vs = comp.get((best, "graph2"))
    chosen = best
    if best == "graph2" or vs is None:
        out = [f"Recommended next-waypoint model: **{best}** ({_f(value[best]['value'])} bits/step), "
               "the lowest"]
    elif vs["verdict"] == "better":
        out = [f"Recommended next-waypoint model: **{best}** ({_f(value[best]['value'])} bits/step): "
               f"it beats graph2, {_verdict_cell(vs)}"]
    else:
        chosen = "graph2"
        why = ("one held-out segment, no interval to tell" if vs["verdict"] == "no interval"
               else vs["verdict"])
        out = [f"Recommended next-waypoint model: **graph2** ({_f(value['graph2']['value'])} "
               f"bits/step): the lowest, {best} ({_f(value[best]['value'])}), does not beat it "
               f"({why}: {vs['diff']:+.2f})"]
    floor = comp.get((best, "entropy_rate"))
    if floor is not None:
        out.append(f". Gap of {best} to the entropy-rate estimate "
                   f"({_f(value['entropy_rate']['value'])} bits/step, an estimate from each held-out "
                   f"trajectory alone, not a bound): {_verdict_cell(floor)}")
    out.append(f". {_where(chosen)}")
    return "".join(out) + ".\n"


def _where(model: str) -> str:
    """Where a bot finds the recommended model: ppm and bc in the model stage's artifact;
    graph and graph2 only in the graph stage's tables."""
    if model in ("ppm", "bc"):
        return (f"A bot reads it from the model stage's artifact, fitted there on all the map's "
                f"demos: `load(folder).next_waypoint.distribution(\"{model}\", ...)`; evaluate's "
                f"bayes agent uses each fold's own fit with `evaluate.bayes_forward = \"{model}\"`")
    return (f"{model} is not exported to the artifact: it is the graph stage's "
            f"`waypoint_transitions{'2' if model == 'graph2' else ''}` table (the artifact's "
            f"`policy` is the state-level P(s'|s); its `next_waypoint` holds ppm and bc)")


def paper_section(runs: pl.DataFrame, metrics: pl.DataFrame, m: str) -> str:
    """Table 1 as the 2004 paper printed it: tasks as rows, SP 1-4 as columns, seconds or -."""
    r = runs.filter((pl.col("map") == m) & (pl.col("protocol") == "paper"))
    if not r.height:
        return "No Table-1 task for the paper protocol: no demonstration of this map has a pickup.\n"
    pf = r.filter(pl.col("model") == "potential_field").sort("task", "spawn")
    spawns = sorted(set(pf["spawn"].to_list()))
    rows = []
    for (task,), g in pf.group_by(["task"], maintain_order=True):
        cells = [f"Set {task + 1}", " -> ".join(g["goal_items"][0].to_list()),
                 _f(g["human_s"][0], 1), str(g["demonstrations"][0])
                 + (" (in sample)" if g["in_sample"][0] else "")]
        for s in spawns:
            x = g.filter(pl.col("spawn") == s)
            cells.append("" if not x.height else ("-" if not x["solved"][0] else _f(x["time_s"][0], 1)))
        rows.append(cells)
    n_in = int(pf.group_by("task").agg(pl.col("in_sample").first())["in_sample"].sum())
    out = ["Table 1 as the paper ran it (one bot per task, fitted on that task's demonstrations; "
           "the last demonstration held out and timed as `human s`; seconds to take every item "
           "in order, - = not within the limit)"
           + (f"; {n_in} tasks demonstrated once run in sample" if n_in else "") + ":\n",
           _table(["task", "items", "human s", "demos", *[f"SP {s}" for s in spawns]], rows[:40])]
    if len(rows) > 40:
        out.append(f"\n({len(rows) - 40} more tasks in the `runs` table)")
    pooled = metrics.filter((pl.col("map") == m) & (pl.col("test_demo") == ALL))
    agent_rows = []
    for a in AGENTS:
        ra = r.filter((pl.col("model") == a) & pl.col("solved") & (pl.col("human_s") > 0))
        med = (ra["time_s"] / ra["human_s"]).median() if ra.height else None
        cells = [a]
        for metric in ("table1_paper_solved", "table1_paper_time_ratio"):
            x = pooled.filter((pl.col("metric") == metric) & (pl.col("model") == a))
            cells.append(_ci(x.row(0, named=True)) if x.height else "n/a")
        agent_rows.append(cells + [_f(med)])
    out.append("\n" + _table(["agent", "solved SP 1-4 [CI]", "time / human, mean [CI]",
                              "time / human, median"], agent_rows))
    return "\n".join(out) + "\n"


def table1_section(runs: pl.DataFrame, metrics: pl.DataFrame, spawns: pl.DataFrame, m: str,
                   forward: list[str] | None = None) -> str:
    """The held-out Table 1 of map ``m``; ``forward``: each fold's ``bayes_forward``, so the
    header says which P(s'|s) the ``bayes`` rows walked with."""
    if "protocol" in runs.columns:
        runs = runs.filter(pl.col("protocol") == "held_out")
        spawns = spawns.filter(pl.col("test_demo") != "paper")
    r = runs.filter(pl.col("map") == m)
    if not r.height:
        return "No Table-1 task: the held-out demos of this map have no item pickups.\n"
    sp = spawns.filter(pl.col("map") == m)
    src = ", ".join(sorted(set(sp["source"].to_list()))) or "none"
    n_sp = int(sp.group_by("test_demo").len()["len"].min()) if sp.height else 0
    out = [f"Spawn points from {src}" + (f" ({n_sp} per fold: fewer than 4 in the data)"
                                         if n_sp < 4 else "") + "."]
    if forward:
        used = {x: forward.count(x) for x in sorted(set(forward))}
        out.append("The `bayes` agent's P(s'|s): " + ", ".join(
            f"{x}{' (the paper’s state graph)' if x == 'graph' else ''} in {c} of {len(forward)} folds"
            for x, c in used.items()) + " (`evaluate.bayes_forward`).")
    pf = r.filter(pl.col("model") == "potential_field").sort("test_demo", "task", "spawn")
    rows = []
    for (td, task), g in pf.group_by(["test_demo", "task"], maintain_order=True):
        items = " -> ".join(g["goal_items"][0].to_list())
        human = g["human_s"][0]
        cells = [f"{td[:8]}/{task}", items, _f(human, 1)]
        for s in range(0, 5):
            x = g.filter(pl.col("spawn") == s)
            cells.append("" if not x.height else ("-" if not x["solved"][0] else _f(x["time_s"][0], 1)))
        rows.append(cells)
    out.append("Table 1 on held-out players (a held-out player's pickups by the models of the "
               "others), potential field (seconds to take every item in order; - = not within "
               "the limit):\n")
    out.append(_table(["task", "items", "human s", "SP 0", "SP 1", "SP 2", "SP 3", "SP 4"], rows[:40]))
    if len(rows) > 40:
        out.append(f"\n({len(rows) - 40} more tasks in the `runs` table)")
    pooled = metrics.filter((pl.col("map") == m) & (pl.col("test_demo") == ALL))
    agent_rows = []
    for a in AGENTS:
        cells = [a]
        for metric in ("table1_solved", "table1_time_ratio", "visit_jsd"):
            x = pooled.filter((pl.col("metric") == metric) & (pl.col("model") == a))
            cells.append(_ci(x.row(0, named=True)) if x.height else "n/a")
        agent_rows.append(cells)
    out.append("\n" + _table(["agent", "solved SP 1-4 [CI]", "time / human, SP 0 [CI]",
                              "visit JSD bits [CI]"], agent_rows))
    return "\n".join(out) + "\n"


def humanness_section(h: pl.DataFrame, m: str) -> str:
    x = h.filter(pl.col("map") == m)
    if not x.height:
        return ""
    rows = []
    for a in AGENTS:
        cells = [a]
        for metric in ("path_length", "revisit_rate", "turn_angle"):
            y = x.filter((pl.col("model") == a) & (pl.col("metric") == metric))
            cells.append(_f(y["ks"][0]) if y.height else "n/a")
        rows.append(cells)
    return "Humanness (KS distance to the humans' walks, 0 = same):\n\n" + _table(
        ["agent", "path length", "revisit rate", "turn angle"], rows) + "\n"


def curve_section(curve: pl.DataFrame, m: str) -> str:
    c = curve.filter(pl.col("map") == m)
    if not c.height:
        return "No learning curve: fewer than two training demos.\n"
    want = [("next_waypoint_nll", "graph"), ("next_waypoint_nll", "graph2"),
            ("next_waypoint_nll", "kernel"), ("action_nll", "eq4"), ("action_nll", "eq4_fit"),
            ("action_nll", "prev_only"), ("action_nll", "state_only")]
    rows = []
    for n in sorted(set(c["train_demos"].to_list())):
        cells = [str(n)]
        for metric, model in want:
            y = c.filter((pl.col("train_demos") == n) & (pl.col("metric") == metric)
                         & (pl.col("model") == model))
            cells.append(_ci(y.row(0, named=True)) if y.height else "n/a")
        rows.append(cells)
    return "Learning curve (one fold, bits/step):\n\n" + _table(
        ["train demos", "waypoint: graph", "graph2", "kernel", "action: eq4", "eq4_fit",
         "prev_only", "state_only"], rows) + "\n"


def render(tables: dict, params, names: dict[str, str] | None = None, upstream=None,
           warnings: list[str] | None = None) -> str:
    names = names or {}
    t = {k: pl.from_arrow(v) for k, v in tables.items()}
    folds = t["folds"]
    out = ["# Evaluation: do the models imitate the humans?", ""]
    if not folds.height:
        out.append("No map had a fold to evaluate.")
    for (m,), f in folds.group_by(["map"], maintain_order=True):
        demos = sorted(set(sum(f["test_demos"].to_list(), [])))
        shift = f["vocabulary_jsd"].drop_nulls()
        out += [f"## {m}", "",
                f"{len(demos)} held-out demos in {f.height} folds ({f['split'][0]}): "
                + ", ".join(names.get(d, d[:12]) for d in demos) + ". "
                + (f"Action vocabulary shift train/test: JSD {shift.mean():.2f} bits. "
                   if len(shift) else "")
                + "eq4_fit weights: " + "; ".join(
                    "(" + ", ".join(f"{w:.2f}" for w in ws) + ")" for ws in f["eq4_weights"].to_list()),
                "", verdict_section(t["metrics"], t["comparisons"], m),
                recommendation(t["metrics"], t["comparisons"], m),
                paper_section(t["runs"], t["metrics"], m),
                table1_section(t["runs"], t["metrics"], t["spawns"], m,
                               f["bayes_forward"].drop_nulls().to_list()
                               if "bayes_forward" in f.columns else None),
                humanness_section(t["humanness"], m), curve_section(t["learning_curve"], m)]
    out.append(NOTES)
    if warnings:
        out += ["## Warnings", ""] + [f"- {w}" for w in warnings] + [""]
    return "\n".join(out)
