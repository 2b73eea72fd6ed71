"""model recording: the potential fields, and the field agent against the humans.

Per map (at most ``max_maps``):

* ``/world/<map>/graph``: the waypoint edges, thin and grey, for orientation;
* ``/world/<map>/field/s<situation>/potential``: every waypoint coloured by the
  rank of its potential f_j (eq. 1) in that situation (dark = low, yellow =
  high; the agent climbs towards yellow), for the ``max_situations`` situations
  with most training patterns; ``.../force``: the learned F_i as vertical
  arrows (orange up = attracting, blue down = repelling), the largest
  ``FORCE_QU`` long;
* ``/world/<map>/runs/p<pattern>/{human,bot}``: for ``max_runs`` observed
  movement patterns, the human's waypoint sequence and the potential-field
  agent's walk from the same start (``goal_reach`` budget), as static strips and
  as moving points on the timelines (human at its recorded serverframes, bot one
  waypoint per human-median step time);
* ``/docs/model/<map>``: the ``models`` row and the goal-reach share.
* ``/world/<map>/level``: the map's geometry from the ``world`` stage, when its
  BSP was given (:func:`stages.views.worldmesh.world_mesh`; nothing otherwise).
"""

from __future__ import annotations

import math

import numpy as np
import polars as pl

from pipeline import recording as R
from stages.demo.protocol import FRAME_TIME_S

from . import path, tables, xyz
from .worldmesh import world_mesh

MAX_MAPS = 4
MAX_SITUATIONS = 6       # situations shown as fields (most patterns first)
MAX_RUNS = 4             # patterns replayed against the agent per map
FORCE_QU = 160.0         # arrow length (qu) of the strongest force
HUMAN, BOT = (235, 235, 235), (255, 140, 30)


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


def rank_colors(values: np.ndarray) -> np.ndarray:
    """Colour by rank within the field: eq. 1 potentials are sharply peaked at the
    forces, and the agent only compares neighbours, so order is what matters."""
    v = np.asarray(values, np.float64)
    ok = np.isfinite(v)
    rank = np.full(v.shape, np.nan)
    rank[ok] = np.argsort(np.argsort(v[ok], kind="stable"), kind="stable")
    return R.colormap(rank, low=0.1)


def field_arrays(agent, s: int, n: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Potential and force of every waypoint (ids 0..n-1) in situation ``s``, from
    the loaded artifact (the ``forces`` table keeps only waypoints with a force)."""
    if agent is None:
        return None
    rows = np.flatnonzero(np.asarray(agent.situations_) == s)
    if not len(rows):
        return None
    pot = np.full(n, np.nan)
    force = np.zeros(n)
    m = min(n, agent.potentials_.shape[1])
    pot[:m] = agent.potentials_[rows[0], :m]
    force[:m] = agent.forces_[rows[0], :m]
    return pot, force


def _log_field(rec: R.Recording, m: str, s: int, f: pl.DataFrame, nodes: pl.DataFrame,
               agent) -> None:
    pos = xyz(nodes.to_arrow())
    ids = nodes["waypoint"].to_numpy()
    arrays = field_arrays(agent, s, int(ids.max(initial=-1)) + 1)
    if arrays is not None:
        pot, force = arrays[0][ids], arrays[1][ids]
    else:
        j = nodes.select(["waypoint"]).join(f, on="waypoint", how="left")
        pot = j["potential"].to_numpy().astype(np.float64)
        force = np.nan_to_num(j["force"].to_numpy().astype(np.float64))
    base = path("world", m, "field", f"s{s}")
    rec.static_points(f"{base}/potential", pos, colors=rank_colors(pot), radii=R.ui_radius(4))
    top = np.abs(force).max() if force.size else 0.0
    if top > 0:
        vec = np.zeros_like(pos)
        vec[:, 2] = force / top * FORCE_QU
        keep = force != 0
        rec.static_arrows(f"{base}/force", pos[keep], vec[keep],
                          colors=np.where((force[keep] > 0)[:, None], [[250, 120, 40]],
                                          [[80, 120, 255]]).astype(np.uint8),
                          radii=R.ui_radius(1.5))


def _log_runs(rec: R.Recording, m: str, runs: pl.DataFrame, nodes: pl.DataFrame, agent,
              factor: float, min_steps: int) -> list[str]:
    ids = nodes["waypoint"].to_numpy()
    lut = np.full((int(ids.max(initial=-1)) + 2, 3), np.nan, np.float32)  # last row: unknown
    lut[ids] = xyz(nodes.to_arrow())
    lines, offset = [], 0.0
    for (pattern,), g in runs.group_by(["pattern"], maintain_order=True):
        wps = g["waypoint"].to_list()
        fr = g["frame"].to_numpy().astype(np.float64)
        human_t = (fr - fr[0]) * FRAME_TIME_S if np.isfinite(fr).all() else np.arange(len(wps)) * 1.0
        step_s = float(np.median(np.diff(human_t))) if len(wps) > 1 else 1.0
        budget = max(min_steps, math.ceil(factor * len(wps)))
        ok, walk = agent.run_to_goal(wps[0], int(g["situation"][0]), wps[-1], budget)
        base = path("world", m, "runs", f"p{pattern}")
        for who, seq, t, color in (("human", wps, human_t, HUMAN),
                                   ("bot", walk, np.arange(len(walk)) * step_s, BOT)):
            idx = np.asarray(seq, np.int64)
            pts = lut[np.where((idx >= 0) & (idx < len(lut) - 1), idx, -1)]
            rec.static_strips(f"{base}/{who}_path", [pts], colors=[color],
                              radii=R.ui_radius(2.0 if who == "bot" else 1.5))
            rec.point_style(f"{base}/{who}", color=np.asarray(color, np.uint8),
                            radius=R.ui_radius(6))  # once, static: not a value per point
            rec.points(f"{base}/{who}", pts, times=offset + t, frames=np.arange(len(seq)))
        lines.append(f"- pattern {pattern}: {len(wps)} waypoints {wps[0]} -> {wps[-1]}; "
                     f"agent {'reached' if ok else 'missed'} the goal in {len(walk) - 1} moves "
                     f"(budget {budget}); runs from t = {offset:.1f} s")
        offset += max(human_t[-1], (len(walk) - 1) * step_s) + 2.0
    return lines


def log(ctx, rec: R.Recording, params=None, *, max_maps: int = MAX_MAPS,
        max_situations: int = MAX_SITUATIONS, max_runs: int = MAX_RUNS) -> None:
    """Log fields and agent runs per map (bounds: defaults above)."""
    from stages.learn.artifact import load  # the artifacts are the model; the view only reads them

    # maps with most training patterns first (the best-supported fields)
    models = pl.from_arrow(ctx.table("model", "models")).sort(
        ["n_patterns", "map"], descending=[True, False], nulls_last=True)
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
                     ab.select(["x_d", "y_d", "z_d"]).to_numpy(), colors=[(90, 90, 100)],
                     radii=R.ui_radius(0.5))
        agent = load(ctx.files("model") / row["artifact"]).potential_field \
            if row.get("artifact") else None
        fm = forces.filter(pl.col("map") == m)
        sits = top_situations(fm, pats, max_situations)
        for s in sits:
            _log_field(rec, m, s, fm.filter(pl.col("situation") == s), nodes, agent)
        runs = pick_runs(pats, max_runs)
        notes = []
        if len(runs) and agent is not None:
            notes = _log_runs(rec, m, runs, nodes, agent, factor, min_steps)
        world_mesh(ctx, rec, m)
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
        level = path("world", m, "level")
        fields = [R.view_3d(path("world", m), name=f"{m} situation {s}: potential (colour), force",
                            contents=[graph, level, path("world", m, "field", f"s{s}") + "/**"], eye=eye)
                  for s in sits]
        replay = [R.view_3d(path("world", m), name=f"{m} pattern {p}: human (white) vs agent (orange)",
                            contents=[graph, level, path("world", m, "runs", f"p{p}") + "/**"], eye=eye)
                  for p in runs]
        left = R.tabs(*fields) if fields else R.view_3d(path("world", m), eye=eye)
        right = R.grid(*replay, columns=2) if replay else R.view_doc(path("docs", "model", m))
        tabs.append(R.row(left, R.column(right, R.view_doc(path("docs", "model", m), name="summary"),
                                         shares=[4, 1]), name=m))
    root = (tabs[0] if len(tabs) == 1 else R.tabs(*tabs)) if tabs else R.view_3d("/world")
    return R.layout(root)
