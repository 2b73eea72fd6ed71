"""The evaluate stage's tables from its folds: values, intervals, verdicts.

Every prediction metric is a mean over steps: bits per step (``*_nll``) or
top-1 accuracy (``*_top1``), per fold (``test_demo``) and pooled over a map's
folds (``test_demo = all``), with a 95% bootstrap interval over held-out
segments (:mod:`.bootstrap`). ``comparisons`` pits each learned model against
each baseline of its metric (and ``next_waypoint``'s against ``graph2`` and the
``entropy_rate`` floor, :data:`REFERENCES`) on the pooled rows with a *paired* interval of the
difference (same resampled segments for both): ``better``, ``worse`` or
``within noise``. Table-1 metrics resample tasks; ``visit_jsd`` compares the
waypoints the agents' runs entered with those the humans' walks of the same
tasks entered (Jensen-Shannon divergence, bits).
"""

from __future__ import annotations

import numpy as np
import polars as pl

from . import bootstrap as B
from . import humanness

ALL = "all"
PREDICTION = ("next_waypoint", "next_state", "action", "action_change")
BASELINES = {"next_waypoint": ("kernel", "frequency", "uniform"),
             "next_state": ("kernel", "frequency", "uniform"),
             "action": ("prior", "prev_only", "state_only", "uniform"),
             "action_change": ("prior", "prev_only", "state_only", "uniform")}
LEARNED = {"next_waypoint": ("graph", "graph2", "ppm", "bc"), "next_state": ("graph",),
           "action": ("eq4", "eq4_fit", "bc_action"), "action_change": ("eq4", "eq4_fit", "bc_action")}
#: what the learned models are also compared with: the papers' best (``graph2``) and the
#: estimated floor (``entropy_rate``, a reference row, not a model: :mod:`.next_move`)
REFERENCES = {"next_waypoint": ("graph2", "entropy_rate"), "action": ("eq4_fit",),
              "action_change": ("eq4_fit",)}
#: ablations: a learned model against itself without some features (``bc`` without the
#: situation, :mod:`.next_move`), a paired interval of what those features add
ABLATIONS = {"next_waypoint": {"bc": ("bc_no_situation",)}}
ROW_SCHEMA = {"map": pl.String, "test_demo": pl.String, "metric": pl.String, "model": pl.String,
              "value": pl.Float64, "ci_low": pl.Float64, "ci_high": pl.Float64, "steps": pl.Int64,
              "covered": pl.Int64, "unseen": pl.Int64, "nll_seen": pl.Float64, "split": pl.String}


def js_divergence(p: np.ndarray, q: np.ndarray) -> float:
    """Jensen-Shannon divergence in bits (0 = identical, 1 = disjoint support)."""
    p = np.asarray(p, float) / np.sum(p)
    q = np.asarray(q, float) / np.sum(q)
    m = 0.5 * (p + q)

    def kl(a: np.ndarray) -> float:
        nz = a > 0
        return float(np.sum(a[nz] * np.log2(a[nz] / m[nz])))

    return 0.5 * kl(p) + 0.5 * kl(q)


def _rows_for(group: pl.DataFrame, units: list, w: np.ndarray, key: dict) -> tuple[list[dict], dict]:
    """NLL and top-1 rows of every model of one (map, test_demo, metric) group."""
    out, reps = [], {}
    base = pl.DataFrame({"segment": units}, schema={"segment": group.schema["segment"]})
    for (model,), g in group.group_by(["model"], maintain_order=True):
        d = base.join(g, on="segment", how="left").fill_null(0)
        steps, bits, hits = (d[c].to_numpy().astype(np.float64) for c in ("steps", "bits", "hits"))
        covered, unseen, seen_bits = (d[c].to_numpy() for c in ("covered", "unseen", "seen_bits"))
        n = steps.sum()
        r_nll = B.ratio_replicates(w, bits, steps)
        reps[model] = r_nll
        n_seen = covered.sum() - unseen.sum()
        common = {**key, "model": model, "steps": int(n), "covered": int(covered.sum()),
                  "unseen": int(unseen.sum())}
        lo, hi = B.interval(r_nll)
        out.append({**common, "metric": f"{key['metric']}_nll", "value": bits.sum() / n if n else np.nan,
                    "ci_low": lo, "ci_high": hi,
                    "nll_seen": float(seen_bits.sum() / n_seen) if n_seen else None})
        lo, hi = B.interval(B.ratio_replicates(w, hits, steps))
        out.append({**common, "metric": f"{key['metric']}_top1", "value": hits.sum() / n if n else np.nan,
                    "ci_low": lo, "ci_high": hi, "nll_seen": None})
    return out, reps


def prediction_rows(sums: pl.DataFrame, splits: dict[str, str], n_boot: int, seed: int
                    ) -> tuple[list[dict], list[dict]]:
    """Per fold and pooled metric rows, and the pooled comparisons, from per-segment sums
    (``map, test_demo, metric, model, segment, steps, bits, hits, covered, unseen, seen_bits``)."""
    rows, comparisons = [], []
    for (m, test_demo, metric), g in sums.group_by(["map", "test_demo", "metric"], maintain_order=True):
        units = sorted(g["segment"].unique().to_list())
        w = B.segment_weights(len(units), n_boot, seed, m, test_demo, metric)
        r, _ = _rows_for(g, units, w, {"map": m, "test_demo": test_demo, "metric": metric,
                                        "split": splits.get(m, "")})
        rows += r
    for (m, metric), g in sums.group_by(["map", "metric"], maintain_order=True):
        units = sorted(g["segment"].unique().to_list())
        w = B.segment_weights(len(units), n_boot, seed, m, ALL, metric)
        r, reps = _rows_for(g, units, w, {"map": m, "test_demo": ALL, "metric": metric,
                                           "split": splits.get(m, "")})
        rows += r
        values = {x["model"]: x["value"] for x in r if x["metric"] == f"{metric}_nll"}
        for model in LEARNED.get(metric, ()):
            for base in (BASELINES.get(metric, ()) + REFERENCES.get(metric, ())
                         + ABLATIONS.get(metric, {}).get(model, ())):
                if model != base and model in reps and base in reps:
                    lo, hi = B.interval(reps[model] - reps[base])
                    comparisons.append({"map": m, "metric": f"{metric}_nll", "model": model,
                                        "baseline": base, "diff": values[model] - values[base],
                                        "ci_low": lo, "ci_high": hi, "verdict": B.verdict(lo, hi)})
    return rows, comparisons


def table1_rows(runs: pl.DataFrame, visits: dict[tuple[str, str], dict[str, np.ndarray]],
                splits: dict[str, str], n_boot: int, seed: int, protocol: str = "held_out"
                ) -> list[dict]:
    """``table1_solved`` (SP 1-4), ``table1_time_ratio`` (SP 0, solved) and ``visit_jsd``
    per fold and pooled, each with a bootstrap over tasks. For ``protocol="paper"``
    (no own start: every run is from SP 1-4) ``table1_paper_solved`` and
    ``table1_paper_time_ratio`` (solved runs, over the held-out demonstration's time)."""
    out = []
    if "protocol" in runs.columns:
        runs = runs.filter(pl.col("protocol") == protocol)
    if not runs.height:
        return out
    paper = protocol == "paper"
    timed_spawn = (pl.col("spawn") > 0) if paper else (pl.col("spawn") == 0)
    names = (("table1_paper_solved", "table1_paper_time_ratio") if paper
             else ("table1_solved", "table1_time_ratio"))
    runs = runs.with_columns(unit=pl.col("test_demo") + ":" + pl.col("task").cast(pl.String))
    for scope in (ALL,) if paper else ("fold", ALL):  # the paper's tasks are the map's, not a fold's
        keys = ["map", "test_demo"] if scope == "fold" else ["map"]
        for key, g in runs.group_by(keys, maintain_order=True):
            m = key[0]
            test_demo = key[1] if scope == "fold" else ALL
            units = sorted(g["unit"].unique().to_list())
            w = B.weights(len(units), n_boot, seed, m, test_demo, "table1")
            for (model,), a in g.group_by(["model"], maintain_order=True):
                per = pl.DataFrame({"unit": units}).join(a.group_by("unit").agg(
                    solved=(pl.col("solved") & (pl.col("spawn") > 0)).sum(),
                    tried=(pl.col("spawn") > 0).sum(),
                    ratio=pl.when(timed_spawn & pl.col("solved") & (pl.col("human_s") > 0))
                    .then(pl.col("time_s") / pl.col("human_s")).sum(),
                    timed=(timed_spawn & pl.col("solved") & (pl.col("human_s") > 0)).sum()),
                    on="unit", how="left").fill_null(0)
                common = {"map": m, "test_demo": test_demo, "model": model, "covered": None,
                          "unseen": None, "nll_seen": None, "split": splits.get(m, "")}
                for metric, num, den in ((names[0], "solved", "tried"), (names[1], "ratio", "timed")):
                    n, d = per[num].to_numpy().astype(float), per[den].to_numpy().astype(float)
                    lo, hi = B.interval(B.ratio_replicates(w, n, d))
                    out.append({**common, "metric": metric, "value": n.sum() / d.sum() if d.sum() else np.nan,
                                "ci_low": lo, "ci_high": hi, "steps": int(d.sum())})
            if not paper:
                out += _visit_rows(m, test_demo, visits, n_boot, seed, splits.get(m, ""), scope)
    return out


JSD_REPLICATES = 200  # each replicate recomputes a divergence over every waypoint


def _visit_rows(m: str, test_demo: str, visits, n_boot: int, seed: int, split: str,
                scope: str) -> list[dict]:
    """visit_jsd per agent: per fold from its tasks' visits; pooled as the task-weighted
    mean of the folds (waypoint ids are a fold's own, so visits never mix across folds).
    Intervals resample each fold's tasks."""
    folds = [(td, v) for (mm, td), v in visits.items() if mm == m and (scope == ALL or td == test_demo)]
    folds = [(td, v) for td, v in folds if len(v["human"])]
    if not folds:
        return []
    out = []
    agents = [a for a in folds[0][1] if a != "human"]
    ws = {td: B.weights(len(v["human"]), min(n_boot, JSD_REPLICATES), seed, m, td, "visits")
          for td, v in folds}
    for a in agents:
        vals, reps, weights = [], [], []
        for td, v in folds:
            h, g = v["human"], v[a]
            vals.append(js_divergence(g.sum(0) + 1e-12, h.sum(0) + 1e-12))
            reps.append(np.array([js_divergence(wb @ g + 1e-12, wb @ h + 1e-12) for wb in ws[td]]))
            weights.append(len(h))
        wt = np.asarray(weights, float)
        value = float(np.average(vals, weights=wt))
        lo, hi = B.basic_interval(value, np.average(np.vstack(reps), axis=0, weights=wt))
        out.append({"map": m, "test_demo": test_demo, "model": a, "metric": "visit_jsd",
                    "value": value, "ci_low": lo, "ci_high": hi,
                    "steps": int(wt.sum()), "covered": None, "unseen": None, "nll_seen": None,
                    "split": split})
    return out


def humanness_rows(human: dict[str, dict[str, list[float]]],
                   agents: dict[str, dict[str, dict[str, list[float]]]]) -> list[dict]:
    """Per map, agent and metric: KS and W1 distances to the humans (samples pooled over folds)."""
    out = []
    for m, by_agent in agents.items():
        for agent, samples in by_agent.items():
            for metric in humanness.METRICS:
                out.append({"map": m, "model": agent, "metric": metric,
                            **humanness.distances(samples[metric], human[m][metric])})
    return out
