"""Goal-directed behaviour as distributions, as the 2004 paper's second experiment judged it.

A bot trained on many players is not asked to repeat one player's pickups; it is
asked whether it goes for items as the players do. Each agent walks, with no goal,
from each held-out segment's start for as long as that segment lasted (at most
``MAX_SECONDS``, ``MAX_SEGMENTS`` segments a fold, the longest first), taking every
item whose spot it enters (back after ``RESPAWN_S``, deathmatch's respawn of most
items). Against the held-out humans of the same segments, per map:

* ``pickup_rate_ratio``: the agent's pickups over the humans' in the same time;
* ``next_item_jsd``: the Jensen-Shannon divergence (bits) of the item taken next
  given the situation, the agent's against the humans'. The situation is the item taken
  before (P(previous item, item)): the prototypes' ids are a fold's own, and a walk's
  simulated health and armor (no fights) would never meet the humans' prototypes;
* ``pickup_interval_ks``: the two-sample KS statistic of the times between pickups.

``shortest_path`` needs a goal, so it has no free walk. Intervals resample segments.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import polars as pl

from schemas.evaluate import ALL

from . import bootstrap as B
from .metrics import js_divergence
from .rollouts import picked_up

RESPAWN_S = 30.0
MAX_SEGMENTS = 20
MAX_SECONDS = 300.0
MIN_SECONDS = 5.0
FREE_AGENTS = ("potential_field", "bayes", "random_walk", "pheromone_only")
KEY = ["demo_id", "client", "frame"]
SEG = ["demo_id", "client", "segment"]


@dataclass
class Pickups:
    """One walk's pickups: when and what."""

    seconds: float
    times: list[float] = field(default_factory=list)
    items: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Start:
    """Where a held-out segment began, and the human's pickups over it."""

    node: int
    xyz: tuple[float, float, float]
    status: dict
    human: Pickups


def starts(test: pl.DataFrame, test_pick: pl.DataFrame, states: pl.DataFrame,
           max_segments: int = MAX_SEGMENTS, max_seconds: float = MAX_SECONDS) -> list[Start]:
    """The held-out segments to walk from (the longest ``max_segments`` of at least
    ``MIN_SECONDS``), each with the human's pickups in its first ``max_seconds``."""
    live = test.filter(pl.col("alive").fill_null(True))
    if not live.height:
        return []
    seg = (live.sort(KEY).group_by(SEG, maintain_order=True)
           .agg(pl.col("frame").first(), pl.col("time_s").first().alias("t0"),
                (pl.col("time_s").last() - pl.col("time_s").first()).alias("s"),
                pl.col("waypoint").first(), pl.col("x").first(), pl.col("y").first(),
                pl.col("z").first()))
    seg = seg.filter(pl.col("s") >= MIN_SECONDS).sort(["s", *SEG], descending=[True, False, False, False])
    seg = seg.head(max_segments).with_columns(pl.col("s").clip(upper_bound=max_seconds))
    seg = seg.join(states.select(*KEY, "health", "armor", "inventory", "has_weapon"), on=KEY,
                   how="left", maintain_order="left")  # the status where the segment starts
    picks = (test_pick.join(seg.select(*SEG, "t0", "s"), on=SEG)
             .filter(pl.col("time_s") - pl.col("t0") <= pl.col("s")).sort(KEY)
             .group_by(SEG).agg((pl.col("time_s") - pl.col("t0")).alias("times"),
                                pl.col("item").alias("items")))
    seg = seg.join(picks, on=SEG, how="left", maintain_order="left")
    return [Start(int(r["waypoint"]), (float(r["x"]), float(r["y"]), float(r["z"])),
                  {"health": 100 if r["health"] is None else r["health"], "armor": r["armor"] or 0,
                   "inventory": list(r["inventory"] or []), "has_weapon": bool(r["has_weapon"])},
                  Pickups(float(r["s"]), list(r["times"] or []), list(r["items"] or [])))
            for r in seg.iter_rows(named=True)]


def free_play(agent, start: int, status: dict, spots: dict, situations, clock, seconds: float,
              weapon_of_interest: str = "Railgun") -> Pickups:
    """``agent`` walking ``seconds`` of game time with no goal; what it picked up."""
    out = Pickups(seconds)
    taken: dict[tuple[int, int], float] = {}
    node, t = int(start), 0.0

    def arrive(node: int, t: float, status: dict) -> dict:
        for i, spot in enumerate(spots.get(node, [])):
            if t - taken.get((node, i), -RESPAWN_S) >= RESPAWN_S:
                taken[(node, i)] = t
                out.times.append(t)
                out.items.append(spot.item)
                status = {**picked_up(status, spot.item, weapon_of_interest), "pickup_t": t}
        status["t"] = t  # the walk's clock, which an agent's time features read
        return status

    status = arrive(node, t, dict(status))
    while True:
        nxt = int(agent.step(node, situations.of(status), -1, status))
        dt = clock.seconds(node, nxt)
        if t + dt > seconds:
            return out
        t += dt
        node = nxt
        status = arrive(node, t, status)


def pairs(w: Pickups) -> list[tuple[str, str]]:
    """(the item taken before, or "" at the start; the item taken) of each pickup."""
    return list(zip(["", *w.items[:-1]], w.items))


def _joint(walks: list[Pickups], index: dict) -> np.ndarray:
    """(walks, cells) counts of (previous item, item) pairs."""
    out = np.zeros((len(walks), max(len(index), 1)))
    for i, w in enumerate(walks):
        for p in pairs(w):
            out[i, index[p]] += 1
    return out


def _intervals(walks: list[Pickups]) -> list[np.ndarray]:
    return [np.diff(np.asarray(w.times, float)) for w in walks]


def _ks(a: np.ndarray, b: np.ndarray) -> float:
    """The two-sample Kolmogorov-Smirnov statistic, as ``scipy.stats.ks_2samp`` gives it,
    without its p-value: the interval's 1,000 replicates per agent need only the statistic,
    and the exact p-value of small samples cost 20x the statistic."""
    if not len(a) or not len(b):
        return float("nan")
    a, b = np.sort(a), np.sort(b)
    both = np.concatenate([a, b])
    diff = np.searchsorted(a, both, side="right") / len(a) - np.searchsorted(b, both, side="right") / len(b)
    return float(max(diff.max(), np.clip(-diff.min(), 0, 1)))


def rows(m: str, folds: list[dict[str, list[Pickups]]], n_boot: int, seed: int, split: str
         ) -> list[dict]:
    """The three metrics rows per agent of map ``m`` (pooled over its folds, ``test_demo = all``).

    ``folds``: per fold, ``{"human": walks, agent: walks}`` aligned by segment. Situation ids
    are a fold's own, so the divergence is per fold, averaged with the humans' pickups as
    weights; the rate and the intervals pool every segment."""
    folds = [f for f in folds if f.get("human")]
    if not folds:
        return []
    out = []
    units = sum(len(f["human"]) for f in folds)
    w = B.weights(units, n_boot, seed, m, "freeplay")
    common = {"map": m, "test_demo": ALL, "covered": None,
              "unseen": None, "nll_seen": None, "split": split}
    human = [h for f in folds for h in f["human"]]
    h_count = np.array([len(h.items) for h in human], float)
    h_gaps = _intervals(human)
    for a in FREE_AGENTS:
        walks = [x for f in folds for x in f.get(a, [])]
        if len(walks) != len(human):
            continue
        a_count = np.array([len(x.items) for x in walks], float)
        rate = a_count.sum() / h_count.sum() if h_count.sum() else float("nan")
        lo, hi = B.interval(B.ratio_replicates(w, a_count, h_count))
        out.append({**common, "model": a, "metric": "pickup_rate_ratio", "value": rate,
                    "ci_low": lo, "ci_high": hi, "steps": units})
        # next item given the situation, per fold, weighted by the humans' pickups
        vals, reps, wts, at = [], [], [], 0
        for f in folds:
            n = len(f["human"])
            seen = {p for x in f["human"] + f[a] for p in pairs(x)}
            index = {p: i for i, p in enumerate(sorted(seen))}
            hj, aj = _joint(f["human"], index), _joint(f[a], index)
            wf = w[:, at:at + n]
            at += n
            if hj.sum() == 0 or aj.sum() == 0:
                continue
            vals.append(js_divergence(aj.sum(0) + 1e-12, hj.sum(0) + 1e-12))
            reps.append(np.array([js_divergence(wb @ aj + 1e-12, wb @ hj + 1e-12)
                                  if (wb @ hj).sum() and (wb @ aj).sum() else np.nan for wb in wf]))
            wts.append(hj.sum())
        if vals:
            value = float(np.average(vals, weights=wts))
            lo, hi = B.basic_interval(value, np.average(np.vstack(reps), axis=0, weights=wts))
            out.append({**common, "model": a, "metric": "next_item_jsd", "value": value,
                        "ci_low": lo, "ci_high": hi, "steps": int(sum(wts))})
        a_gaps = _intervals(walks)
        value = _ks(np.concatenate(a_gaps), np.concatenate(h_gaps))
        rep = []
        for wb in w:
            pick = np.repeat(np.arange(units), wb.astype(int))
            rep.append(_ks(np.concatenate([a_gaps[i] for i in pick] or [np.zeros(0)]),
                           np.concatenate([h_gaps[i] for i in pick] or [np.zeros(0)])))
        lo, hi = B.interval(np.asarray(rep, float))
        out.append({**common, "model": a, "metric": "pickup_interval_ks", "value": value,
                    "ci_low": lo, "ci_high": hi, "steps": int(sum(len(g) for g in h_gaps))})
    return out
