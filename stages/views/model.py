"""model recording: the potential fields, and the field agent against the humans.

Per map (at most ``max_maps``):

* ``/world/<map>/graph``: the waypoint edges, thin and grey, for orientation;
* ``/world/<map>/field/s<situation>/potential``: every waypoint coloured by its
  potential f_j (eq. 1) in that situation (dark = low, yellow = high; the agent
  climbs towards yellow), for the ``max_situations`` situations with most
  training patterns; ``.../force``: the learned F_i as vertical arrows (up =
  attracting, down = repelling), scaled so the largest is ``FORCE_QU`` long;
* ``/world/<map>/runs/p<pattern>/{human,bot}``: for ``max_runs`` observed
  movement patterns, the human's waypoint sequence and the potential-field
  agent's walk from the same start (``goal_reach`` budget), as static strips and
  as moving points on the timelines (human at its recorded serverframes, bot one
  waypoint per human-median step time);
* ``/docs/model/<map>``: the ``models`` row and the goal-reach share.
"""

from __future__ import annotations

import math

import numpy as np
import polars as pl

from pipeline import recording as R

from . import path, tables, xyz

MAX_MAPS = 4
MAX_SITUATIONS = 6       # situations shown as fields (most patterns first)
MAX_RUNS = 4             # patterns replayed against the agent per map
FORCE_QU = 96.0          # arrow length of the strongest force
HUMAN, BOT = (235, 235, 235), (255, 140, 30)
FRAME_S = 0.1            # server frame


def top_situations(forces: pl.DataFrame, patterns: pl.DataFrame, n: int) -> list[int]:
    """Situations with most patterns (then most waypoints with a force)."""
    n_pat = patterns.group_by("situation").agg(pl.col("pattern").n_unique().alias("p"))
    n_wp = forces.group_by("situation").len()
    s = n_wp.join(n_pat, on="situation", how="left").with_columns(pl.col("p").fill_null(0))
    return s.sort(["p", "len", "situation"], descending=[True, True, False]).head(n)[
        "situation"].to_list()


def pick_runs(patterns: pl.DataFrame, n: int) -> pl.DataFrame:
    """The ``n`` longest patterns whose start and goal differ (one row per step)."""
    per = (patterns.sort(["pattern", "step"]).group_by("pattern", maintain_order=True)
                   .agg(pl.col("waypoint").first().alias("start"),
                        pl.col("waypoint").last().alias("goal"), pl.len().alias("length")))
    chosen = (per.filter(pl.col("start") != pl.col("goal"))
                 .sort(["length", "pattern"], descending=[True, False]).head(n))["pattern"]
    return patterns.filter(pl.col("pattern").is_in(chosen.to_list())).sort(["pattern", "step"])


def _log_field(rec: R.Recording, m: str, s: int, f: pl.DataFrame, nodes: pl.DataFrame) -> None:
    j = nodes.select(["waypoint", "x", "y", "z"]).join(f, on="waypoint", how="left")
    pos = xyz(j.to_arrow())
    pot = j["potential"].to_numpy().astype(np.float64)
    base = path("world", m, "field", f"s{s}")
    rec.static_points(f"{base}/potential", pos, colors=R.colormap(pot), radii=10.0)
    force = np.nan_to_num(j["force"].to_numpy().astype(np.float64))
    top = np.abs(force).max() if force.size else 0.0
    if top > 0:
        vec = np.zeros_like(pos)
        vec[:, 2] = force / top * FORCE_QU
        keep = force != 0
        rec.static_arrows(f"{base}/force", pos[keep], vec[keep],
                          colors=np.where((force[keep] > 0)[:, None], [[250, 200, 40]],
                                          [[80, 120, 255]]).astype(np.uint8), radii=2.0)


def _log_runs(rec: R.Recording, m: str, runs: pl.DataFrame, nodes: pl.DataFrame, agent,
              factor: float, min_steps: int) -> list[str]:
    ids = nodes["waypoint"].to_numpy()
    lut = np.full((int(ids.max(initial=-1)) + 2, 3), np.nan, np.float32)  # last row: unknown
    lut[ids] = xyz(nodes.to_arrow())
    lines, offset = [], 0.0
    for (pattern,), g in runs.group_by(["pattern"], maintain_order=True):
        wps = g["waypoint"].to_list()
        fr = g["frame"].to_numpy().astype(np.float64)
        human_t = (fr - fr[0]) * FRAME_S if np.isfinite(fr).all() else np.arange(len(wps)) * 1.0
        step_s = float(np.median(np.diff(human_t))) if len(wps) > 1 else 1.0
        budget = max(min_steps, math.ceil(factor * len(wps)))
        ok, walk = agent.run_to_goal(wps[0], int(g["situation"][0]), wps[-1], budget)
        base = path("world", m, "runs", f"p{pattern}")
        for who, seq, t, color in (("human", wps, human_t, HUMAN),
                                   ("bot", walk, np.arange(len(walk)) * step_s, BOT)):
            idx = np.asarray(seq, np.int64)
            pts = lut[np.where((idx >= 0) & (idx < len(lut) - 1), idx, -1)]
            rec.static_strips(f"{base}/{who}_path", [pts], colors=[color], radii=3.0 if who == "bot" else 2.0)
            rec.points(f"{base}/{who}", pts, times=offset + t,
                       frames=np.arange(len(seq)), colors=np.tile(color, (len(seq), 1)),
                       radii=np.float32(14.0))
        lines.append(f"- pattern {pattern}: {len(wps)} waypoints {wps[0]} -> {wps[-1]}; "
                     f"agent {'reached' if ok else 'missed'} the goal in {len(walk) - 1} moves "
                     f"(budget {budget}); runs from t = {offset:.1f} s")
        offset += max(human_t[-1], (len(walk) - 1) * step_s) + 2.0
    return lines


def log(ctx, rec: R.Recording, params=None, *, max_maps: int = MAX_MAPS,
        max_situations: int = MAX_SITUATIONS, max_runs: int = MAX_RUNS) -> None:
    """Log fields and agent runs per map (bounds: defaults above)."""
    from stages.model import load  # the artifacts are the model; the view only reads them

    models = pl.from_arrow(ctx.table("model", "models")).sort("map")
    forces = pl.from_arrow(ctx.table("model", "forces"))
    g = {k: pl.from_arrow(v) for k, v in tables(ctx, "graph", ["nodes", "edges", "patterns"]).items()}
    factor = getattr(params, "goal_steps_factor", 3.0)
    min_steps = getattr(params, "goal_min_steps", 20)
    layout: dict[str, tuple[np.ndarray, list[int], list[int]]] = {}
    for row in models.head(max_maps).iter_rows(named=True):
        m = row["map"]
        nodes = g["nodes"].filter(pl.col("map") == m).sort("waypoint")
        edges = g["edges"].filter(pl.col("map") == m)
        pats = g["patterns"].filter(pl.col("map") == m)
        pos = nodes.select(["waypoint", "x", "y", "z"])
        ab = (edges.join(pos, left_on="src", right_on="waypoint")
                   .join(pos, left_on="dst", right_on="waypoint", suffix="_d"))
        rec.segments(path("world", m, "graph"), ab.select(["x", "y", "z"]).to_numpy(),
                     ab.select(["x_d", "y_d", "z_d"]).to_numpy(), colors=[(90, 90, 100)], radii=1.0)
        fm = forces.filter(pl.col("map") == m)
        sits = top_situations(fm, pats, max_situations)
        for s in sits:
            _log_field(rec, m, s, fm.filter(pl.col("situation") == s), nodes)
        runs = pick_runs(pats, max_runs)
        notes = []
        if len(runs) and row.get("artifact"):
            agent = load(ctx.files("model") / row["artifact"]).potential_field
            notes = _log_runs(rec, m, runs, nodes, agent, factor, min_steps)
        rec.document(path("docs", "model", m), "\n".join(
            [f"## {m}", *(f"- {k}: {v}" for k, v in row.items() if k != "map"), "", *notes]))
        layout[m] = (xyz(nodes.to_arrow()), sits, runs["pattern"].unique(maintain_order=True).to_list()
                     if len(runs) else [])
    rec.set_blueprint(blueprint(layout))


def blueprint(per_map: dict[str, tuple[np.ndarray, list[int], list[int]]]):
    """Per map: a tab per situation's field, and the human-vs-agent runs in a grid."""
    tabs = []
    for m, (pts, sits, runs) in per_map.items():
        eye = R.eye_over(pts)
        graph = path("world", m, "graph")
        fields = [R.view_3d(path("world", m), name=f"{m} situation {s}: potential (colour), force",
                            contents=[graph, path("world", m, "field", f"s{s}") + "/**"], eye=eye)
                  for s in sits]
        replay = [R.view_3d(path("world", m), name=f"{m} pattern {p}: human (white) vs agent (orange)",
                            contents=[graph, path("world", m, "runs", f"p{p}") + "/**"], eye=eye)
                  for p in runs]
        left = R.tabs(*fields) if fields else R.view_3d(path("world", m), eye=eye)
        right = R.grid(*replay, columns=2) if replay else R.view_doc(path("docs", "model", m))
        tabs.append(R.row(left, R.column(right, R.view_doc(path("docs", "model", m), name="summary"),
                                         shares=[4, 1]), name=m))
    root = (tabs[0] if len(tabs) == 1 else R.tabs(*tabs)) if tabs else R.view_3d("/world")
    return R.layout(root)
