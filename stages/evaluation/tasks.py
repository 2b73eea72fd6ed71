"""The 2004 paper's Table 1 tasks, spawn points and item spots, from the data (or the map).

* A **task** is an ordered sequence of 1 to ``max_goals`` item pickups of one
  held-out segment, taken from ingest's ``events`` (kind ``pickup``): only what
  the player picked up, so a death is never a goal. Each goal is the waypoint
  nearest where the item was taken (the item's true position when the map file
  is known and the pickup was matched to its entity). Stacked items (the next
  pickup at the same waypoint) are one goal; a goal at the task's start is none.
  A segment's first task starts at its first living frame, later ones where
  the previous task's last pickup was. The human's time runs from the start to
  the last pickup.
* **Spawn points** SP 1-4 are where players (re)spawned in training: the first
  living frame of a trajectory or after a death, clustered within
  ``SPAWN_RADIUS``; the 4 largest clusters, each placed on a real respawn
  position (the member nearest the cluster's median). With the map file, the
  ``info_player_deathmatch`` entities instead, the most used first.
* **Item spots** are where an agent picks something up by passing: the map's
  item entities, or (without it) the training pickups' positions per item,
  clustered the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import polars as pl

from stages.learn.prototypes import nearest

SPAWN_RADIUS = 64.0   # qu: respawns at one spawn point land within a few units of each other
ITEM_RADIUS = 96.0    # qu: a pickup is announced up to a player's width from the item
KEY = ["demo_id", "client", "frame"]
XYZ = ["x", "y", "z"]


@dataclass(frozen=True)
class Task:
    """One pickup sequence of a held-out segment."""

    task: int
    demo_id: str
    client: int
    segment: int
    start_node: int
    start_xyz: tuple[float, float, float]
    start_state: dict
    goals: tuple[int, ...]
    goal_items: tuple[str, ...]
    human_s: float
    human_path: tuple[int, ...] = ()
    #: the human's waypoints from the start (or the previous goal) to each goal, ending at it:
    #: the movement patterns of the task's own bot (``stages.evaluation.paper``)
    phases: tuple[tuple[int, ...], ...] = ()
    frames: tuple[int, int] = (0, 0)  # the first and the last frame of the demonstration


@dataclass(frozen=True)
class Spot:
    """A place where an item lies (``node`` = its nearest waypoint)."""

    item: str
    node: int
    xyz: tuple[float, float, float]
    count: int = 1
    source: str = "pickups"


@dataclass
class Spawns:
    """Spawn points of one fold: positions, nearest waypoints, where they came from."""

    xyz: np.ndarray
    nodes: list[int]
    counts: list[int]
    source: str
    notes: list[str] = field(default_factory=list)


def clusters(xyz: np.ndarray, radius: float) -> list[np.ndarray]:
    """Index sets of the points within ``radius`` of each other (single linkage),
    largest first (ties by first member)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = len(xyz)
    if n == 0:
        return []
    pairs = cKDTree(xyz).query_pairs(radius, output_type="ndarray")
    g = csr_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)) if len(pairs) \
        else csr_matrix((n, n))
    _, lab = connected_components(g, directed=False)
    groups = [np.flatnonzero(lab == c) for c in np.unique(lab)]
    return sorted(groups, key=lambda g: (-len(g), int(g[0])))


def _representative(xyz: np.ndarray, members: np.ndarray) -> int:
    """The member nearest the cluster's median: a position that really occurred."""
    med = np.median(xyz[members], axis=0)
    return int(members[np.argmin(np.linalg.norm(xyz[members] - med, axis=1))])


def respawn_positions(rows: pl.DataFrame) -> np.ndarray:
    """Positions of the first living frame of each trajectory and after each death."""
    r = rows.sort(KEY)
    was = pl.col("alive").shift(1).over(["demo_id", "client"])
    first = r.filter(pl.col("alive").fill_null(True) & (was.is_null() | ~was.fill_null(True)))
    return first.select(XYZ).to_numpy().astype(np.float64)


def data_spawns(train: pl.DataFrame, wp_xyz: np.ndarray, n: int) -> Spawns:
    """SP 1..n from the training respawns (source ``respawn``)."""
    pos = respawn_positions(train)
    groups = clusters(pos, SPAWN_RADIUS)[:n]
    xyz = np.array([pos[_representative(pos, g)] for g in groups]).reshape(-1, 3)
    notes = [] if len(groups) >= n else [f"only {len(groups)} spawn positions in the training data"]
    return Spawns(xyz, nearest(xyz, wp_xyz).tolist(), [len(g) for g in groups], "respawn", notes)


def bsp_spawns(spawns: pl.DataFrame, train: pl.DataFrame, wp_xyz: np.ndarray, n: int) -> Spawns:
    """SP 1..n from the map's ``info_player_deathmatch`` entities, the most used first."""
    dm = spawns.filter(pl.col("classname") == "info_player_deathmatch")
    xyz = dm.select(XYZ).to_numpy().astype(np.float64)
    pos = respawn_positions(train)
    if len(pos) and len(xyz):
        near = np.linalg.norm(pos[:, None, :] - xyz[None, :, :], axis=-1) <= 2 * SPAWN_RADIUS
        used = near.sum(axis=0)
    else:
        used = np.zeros(len(xyz), np.int64)
    order = np.argsort(-used, kind="stable")[:n]
    notes = [] if len(order) >= n else [f"the map has only {len(order)} deathmatch spawns"]
    return Spawns(xyz[order], nearest(xyz[order], wp_xyz).tolist(), used[order].tolist(), "bsp", notes)


def pickup_rows(rows: pl.DataFrame, pickups: pl.DataFrame, matched: pl.DataFrame | None = None
                ) -> pl.DataFrame:
    """Pickups of the players in ``rows`` (their living frames), with the frame's segment,
    time, waypoint and position, and the item's position (``ix, iy, iz``): the matched
    entity's where the map is known, else the player's own."""
    ev = pickups.select(KEY + ["item"]).drop_nulls(["item"]).filter(pl.col("item") != "")
    ev = ev.cast({"client": rows.schema["client"], "frame": rows.schema["frame"]})
    live = rows.filter(pl.col("alive").fill_null(True))
    out = ev.join(live.select(KEY + ["segment", "time_s", "waypoint", *XYZ]), on=KEY, how="inner")
    if matched is not None and matched.height:
        m = matched.select(*KEY, pl.col("x").alias("ix"), pl.col("y").alias("iy"),
                           pl.col("z").alias("iz")).drop_nulls().unique(KEY)
        out = out.join(m.cast({"client": out.schema["client"], "frame": out.schema["frame"]}),
                       on=KEY, how="left")
    else:
        out = out.with_columns(ix=pl.lit(None, pl.Float64), iy=pl.lit(None, pl.Float64),
                               iz=pl.lit(None, pl.Float64))
    return out.with_columns(pl.col("ix").fill_null(pl.col("x")), pl.col("iy").fill_null(pl.col("y")),
                            pl.col("iz").fill_null(pl.col("z"))).sort(KEY)


def data_spots(train_pickups: pl.DataFrame, wp_xyz: np.ndarray) -> list[Spot]:
    """Item spots from training pickups: per item, positions clustered within ITEM_RADIUS."""
    spots = []
    for (item,), grp in train_pickups.group_by(["item"], maintain_order=True):
        pos = grp.select("ix", "iy", "iz").to_numpy().astype(np.float64)
        for g in clusters(pos, ITEM_RADIUS):
            c = pos[_representative(pos, g)]
            spots.append(Spot(item, int(nearest(c[None], wp_xyz)[0]), tuple(map(float, c)), len(g)))
    return sorted(spots, key=lambda s: (s.item, s.node))


def bsp_spots(items: pl.DataFrame, wp_xyz: np.ndarray, classnames: dict[str, tuple[str, ...]]
              ) -> list[Spot]:
    """Item spots from the map's item entities (pickup names from their classes)."""
    name_of = {c: name for name, classes in classnames.items() for c in classes}
    out = []
    for cls, x, y, z in items.select("classname", *XYZ).iter_rows():
        name = name_of.get(cls)
        if name is not None:
            xyz = np.array([[x, y, z]], np.float64)
            out.append(Spot(name, int(nearest(xyz, wp_xyz)[0]), (x, y, z), 1, "bsp"))
    return out


def tasks(test: pl.DataFrame, test_pickups: pl.DataFrame, states: pl.DataFrame,
          wp_xyz: np.ndarray, max_goals: int = 3, max_tasks: int = 0, seed: int = 0) -> list[Task]:
    """Pickup sequences of the held-out segments, in chunks of at most ``max_goals``;
    at most ``max_tasks`` of them (0 = all), a seeded sample over every segment."""
    if not test_pickups.height:
        return []
    goal_nodes = nearest(test_pickups.select("ix", "iy", "iz").to_numpy().astype(np.float64), wp_xyz)
    seg_key = ["demo_id", "client", "segment"]
    live = test.filter(pl.col("alive").fill_null(True)).sort(KEY)
    firsts = live.group_by(seg_key).agg(pl.col("frame").min().alias("f0"))
    ev = (test_pickups.with_columns(goal=pl.Series(goal_nodes)).join(firsts, on=seg_key)
          .sort(KEY).with_columns(k=pl.int_range(pl.len()).over(seg_key)))
    ev = ev.with_columns(chunk=pl.col("k") // max_goals)
    chunks = ev.group_by(*seg_key, "chunk", maintain_order=True).agg(
        pl.col("f0").first(), pl.struct("frame", "goal", "item", "time_s").alias("picks"),
        pl.col("frame").last().alias("last"))
    chunks = chunks.with_columns(start=pl.col("last").shift(1).over(seg_key).fill_null(pl.col("f0")))
    if max_tasks and chunks.height > max_tasks:
        chunks = chunks.sample(max_tasks, seed=seed).sort(*seg_key, "chunk")
    st = _start_states(states, chunks)
    wanted = chunks.select(seg_key).unique()
    rows_of = {k: g for k, g in live.join(wanted, on=seg_key, how="semi")
               .group_by(seg_key, maintain_order=True)}
    out: list[Task] = []
    for r in chunks.iter_rows(named=True):
        key = (r["demo_id"], r["client"], r["segment"])
        task = _task(len(out), *key, int(r["start"]), r["picks"], rows_of[key], st)
        if task is not None:
            out.append(task)
    return out


def _start_states(states: pl.DataFrame, chunks: pl.DataFrame) -> dict[tuple, dict]:
    """(demo, client, frame) -> the ``states`` row where each chunk starts (the first, were a
    key repeated): one join, not a scan of the map's states per task."""
    cols = KEY + ["health", "armor", "inventory", "has_weapon"]
    at = (chunks.select("demo_id", "client", pl.col("start").alias("frame")).unique()
          .cast({"client": states.schema["client"], "frame": states.schema["frame"]}))
    hit = states.select(cols).join(at, on=KEY, how="semi", maintain_order="left")
    out: dict[tuple, dict] = {}
    for r in hit.iter_rows(named=True):
        out.setdefault((r["demo_id"], r["client"], r["frame"]), r)
    return out


def _task(index: int, demo: str, client: int, seg: int, start: int, chunk: list[dict],
          rows: pl.DataFrame, states: dict[tuple, dict]) -> Task | None:
    at = rows.filter(pl.col("frame") == start)
    if not at.height:
        return None
    s0 = at.row(0, named=True)
    goals, items, ends = [], [], []
    for p in chunk:
        if (goals and p["goal"] == goals[-1]) or (not goals and p["goal"] == s0["waypoint"]):
            continue  # stacked items are one goal; an item under the start is no goal
        goals.append(int(p["goal"]))
        items.append(str(p["item"]))
        ends.append(int(p["frame"]))
    if not goals:
        return None
    span = rows.filter(pl.col("frame").is_between(start, chunk[-1]["frame"]))
    walked = span["waypoint"].to_numpy()
    phases = _phases(span["frame"].to_numpy(), walked, ends, goals)
    state = states.get((demo, client, start), {})
    return Task(index, demo, int(client), int(seg), int(s0["waypoint"]),
                (float(s0["x"]), float(s0["y"]), float(s0["z"])),
                {"health": state.get("health", 100), "armor": state.get("armor", 0),
                 "inventory": list(state.get("inventory") or []),
                 "has_weapon": bool(state.get("has_weapon") or False)},
                tuple(goals), tuple(items), float(chunk[-1]["time_s"] - s0["time_s"]),
                tuple(int(w) for w in collapse(walked)), phases, (int(start), int(chunk[-1]["frame"])))


def _phases(frames: np.ndarray, walked: np.ndarray, ends: list[int], goals: list[int]
            ) -> tuple[tuple[int, ...], ...]:
    """The walk cut after each goal's pickup frame, each piece closed on its goal's waypoint
    (an item is taken from up to a player's width away, so the walk may end one node short)."""
    cuts = np.searchsorted(frames, ends, side="right")
    out, lo = [], 0
    for hi, goal in zip(cuts, goals):
        piece = [int(w) for w in collapse(walked[lo:hi])]
        if out and out[-1][-1] != (piece[0] if piece else goal):
            piece.insert(0, out[-1][-1])  # a phase starts where the last one ended
        if not piece or piece[-1] != goal:
            piece.append(goal)
        out.append(tuple(piece))
        lo = hi
    return tuple(out)


def collapse(path) -> np.ndarray:
    """A node sequence with consecutive repeats removed."""
    a = np.asarray(path, np.int64)
    return a[np.r_[True, a[1:] != a[:-1]]] if a.size else a
