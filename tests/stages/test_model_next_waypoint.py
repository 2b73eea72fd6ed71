"""The model artifact's next-waypoint models: exported, loaded, the same as evaluate's fit.

A T junction (stem 0-1-2, arms 2-3-4 and 2-5-6) walked 40 times in 4 demos: a hurt
player (40 health, full armor) takes the arm to the Health at 4, a healthy one without
armor the arm to the Jacket Armor at 6, 20 walks each. The waypoints alone say 50/50 at
2 (ppm's counts are equal, so its two arm probabilities are equal); the situation says
which arm, so ``bc`` puts most of its mass on the needed arm.
"""

from __future__ import annotations

import numpy as np
import polars as pl
import pyarrow as pa
import pytest

from pipeline.testing import MemoryContext
from stages import graph, model
from stages.evaluation import move_features as MF
from stages.evaluation import next_move as NM
from stages.evaluation.agents import BayesAgent, Graph
from stages.evaluation.tasks import Spot
from stages.learn.artifact import load
from stages.learn.next_waypoint import NextWaypoint

XY = [(0, 0), (100, 0), (200, 0), (200, 100), (200, 200), (200, -100), (200, -200)]
HURT, BARE = {"health": 40, "armor": 100}, {"health": 100, "armor": 0}
FRAMES_PER_WAYPOINT, SEGMENT_FRAMES = 3, 20


def tables() -> dict[str, dict[str, pa.Table]]:
    """cluster, extract and ingest tables of the planted walks (module docstring)."""
    rows, states, events = [], [], []
    for seg in range(40):
        hurt = seg % 2 == 0
        path, item = ([0, 1, 2, 3, 4], "Health") if hurt else ([0, 1, 2, 5, 6], "Jacket Armor")
        demo, f0 = f"demo{seg % 4}", seg * SEGMENT_FRAMES
        st = HURT if hurt else BARE
        for i, w in enumerate(path):
            for k in range(FRAMES_PER_WAYPOINT):
                frame = f0 + i * FRAMES_PER_WAYPOINT + k
                x, y = XY[w]
                rows.append({"demo_id": demo, "client": 0, "frame": frame, "map": "m",
                             "time_s": frame / 10, "segment": seg, "x": float(x), "y": float(y),
                             "z": 0.0, "alive": True, "waypoint": w, "situation": int(not hurt),
                             "state": min(w, 3), "primitive": (w + i) % 4})
                states.append({"demo_id": demo, "client": 0, "frame": frame, "map": "m",
                               "time_s": frame / 10, "segment": seg, "x": float(x), "y": float(y),
                               "z": 0.0, "alive": True, **st, "inventory": ["Blaster"],
                               "has_weapon": False})
        events.append({"demo_id": demo, "client": 0, "frame": f0 + 4 * FRAMES_PER_WAYPOINT,
                       "kind": "pickup", "item": item, "text": ""})
    wp = pa.table({"map": ["m"] * 7, "waypoint": list(range(7)), "x": [float(p[0]) for p in XY],
                   "y": [float(p[1]) for p in XY], "z": [0.0] * 7, "wins": [1] * 7})
    protos = pa.table({"map": ["m"] * 4, "state": [0, 1, 2, 3], "x": [0.0, 100, 200, 300],
                       "y": [0.0] * 4, "z": [0.0] * 4, "has_weapon": [0.0] * 4, "armor": [0.0] * 4,
                       "wins": [1] * 4})
    situations = pa.table({"map": ["m"] * 2, "situation": [0, 1], "health": [40.0, 100.0],
                           "armor": [100.0, 0.0], "wins": [1] * 2})
    st = pl.DataFrame(states).with_columns(pl.col("client").cast(pl.Int16), pl.col("frame").cast(pl.Int32))
    return {"cluster": {"assignments": pa.Table.from_pylist(rows), "waypoints": wp, "states": protos,
                        "situations": situations},
            "extract": {"primitives": pa.table({"primitive": pa.array(range(4), pa.int32())}),
                        "states": st.to_arrow(),
                        "actions": pa.table({"demo_id": pa.array([], pa.string())})},
            "ingest": {"events": pl.DataFrame(events).with_columns(
                pl.col("client").cast(pl.Int16), pl.col("frame").cast(pl.Int32)).to_arrow()}}


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    t = tables()
    g = graph.run(MemoryContext({"cluster": t["cluster"], "extract": t["extract"]}), graph.Params())
    ctx = MemoryContext({**t, "graph": g})
    model.run(ctx, model.Params())
    folder = tmp_path_factory.mktemp("model")
    for rel, data in ctx.written.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_bytes(data)
    return t, g, load(folder / "m")


def evaluate_fit(t, g):
    """What an evaluate fold fits, on every demo: the same function, called as a fold calls it."""
    a = pl.from_arrow(t["cluster"]["assignments"])
    xyz = np.column_stack([np.array(XY, float), np.zeros(len(XY))])
    pickups = pl.from_arrow(t["ingest"]["events"]).select("demo_id", "client", "frame", "item")
    spots = [Spot("Health", 4, (200.0, 200.0, 0.0)), Spot("Jacket Armor", 6, (200.0, -200.0, 0.0))]
    ctx = MF.context(spots, pl.from_arrow(g["edges"]), xyz, pl.from_arrow(t["extract"]["states"]),
                     pickups)
    base = pl.from_arrow(g["waypoint_transitions"]).select("src", "dst", "base")
    nw, _blind = NM.fit_next_waypoint(a, base, ctx, 0)
    return nw, NM.steps_of(a), ctx


def test_the_artifact_carries_ppm_and_bc_and_predicts_as_evaluates_fit(exported):
    t, g, m = exported
    assert m.meta["format_version"] == 3 and m.next_waypoint.models == ("ppm", "bc")
    nw, steps, ctx = evaluate_fit(t, g)
    # ppm: the loaded counts and discounts give evaluate's distribution on every training step
    mine, theirs = m.next_waypoint.ppm.predict_proba(steps), nw.ppm.predict_proba(steps)
    assert mine.select("row", "dst").equals(theirs.select("row", "dst"))
    np.testing.assert_allclose(mine["p"].to_numpy(), theirs["p"].to_numpy(), rtol=1e-12)
    assert m.next_waypoint.ppm.order_ == nw.ppm.order_
    # and a bot's single step (dict lookups, not joins) gives the same rows, step by step
    for i, r in enumerate(steps.select("h1", "h2", "h3", "h4").iter_rows()):
        recent = [w for w in r[::-1] if w is not None]
        dst, p = m.next_waypoint.distribution("ppm", recent)
        row = theirs.filter(pl.col("row") == i)
        assert dst.tolist() == row["dst"].to_list()
        np.testing.assert_allclose(p, row["p"].to_numpy(), rtol=1e-12)
    np.testing.assert_allclose(m.next_waypoint.bc.coef_, nw.bc.coef_, rtol=1e-12)
    # bc: one step asked as a bot asks it equals the fold's batch features at that step
    x, cand = MF.features(steps, theirs, ctx)
    p_batch = nw.bc.predict_proba(x, cand["row"].to_numpy())
    at = steps.with_row_index("i").filter((pl.col("h1") == 2) & (pl.col("segment") == 0))
    i = int(at["i"][0])  # walk 0 (hurt), at the junction, entered 0.6 s into the life
    sel = (cand["row"] == i).to_numpy()
    dst, p = m.next_waypoint.distribution("bc", [0, 1, 2], HURT | {"inventory": ["Blaster"]},
                                          since_s=0.6, visits={0: 1, 1: 1})  # 0, 1 walked
    assert dst.tolist() == cand["dst"].to_numpy()[sel].tolist()
    np.testing.assert_allclose(p, p_batch[sel], rtol=1e-9)


def test_bc_follows_the_situation_where_ppm_cannot(exported):
    _t, _g, m = exported
    nw = m.next_waypoint
    dst, p_ppm = nw.distribution("ppm", [0, 1, 2])
    share = dict(zip(dst.tolist(), p_ppm.tolist()))
    assert share[3] == pytest.approx(share[5], rel=1e-9)  # 20 walks each way: no side
    for status, arm, other in ((HURT, 3, 5), (BARE, 5, 3)):
        dst, p = nw.distribution("bc", [0, 1, 2], status, since_s=0.6)
        got = dict(zip(dst.tolist(), p.tolist()))
        assert got[arm] > 0.9 > 0.05 > got[other], (status, got)
        assert p.sum() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="nope"):
        nw.distribution("nope", [0])


def test_the_bayes_agent_draws_its_subgoal_from_the_loaded_model(exported):
    """With ``forward_model='bc'`` the agent asks the loaded model once per waypoint it
    enters (not every frame), with its walk so far and status: hurt at the junction, the
    model it asks gives the health arm (3) more than 0.9."""
    _t, _g, m = exported
    xyz = np.column_stack([np.array(XY, float), np.zeros(len(XY))])
    graph_ = Graph(np.array([0, 1, 2, 2, 3, 5]), np.array([1, 2, 3, 5, 4, 6]), np.full(6, 100.0), xyz)
    drawn = []

    class Spy:
        models = ("ppm", "bc")

        def distribution(self, *a, **k):
            dst, p = m.next_waypoint.distribution(*a, **k)
            drawn.append((a[1][-1], dst, p))
            return dst, p

    agent = BayesAgent(m.policy, np.zeros((4, 5)), _Space(), np.zeros((4, 5)), graph_,
                       np.random.default_rng(0), xyz[2], 50.0, Spy(), "bc")
    for node in (0, 0, 0, 1, 1, 2, 2, 2):  # several frames at each waypoint
        agent.step(node, 0, 4, {**HURT, "inventory": []})
    at_junction = [d for d in drawn if d[0] == 2]
    dst, p = at_junction[0][1], at_junction[0][2]
    assert dict(zip(dst.tolist(), p.tolist()))[3] > 0.9
    assert [d[0] for d in drawn] == [0, 1, 2]  # one draw per waypoint entered, not per frame


class _Space:
    """A state space of plain scaling (the bot's loader standardises states by their spread)."""

    def __init__(self, scale=np.ones(5)) -> None:
        self.mean_, self.scale_ = np.zeros(5), np.asarray(scale, float)

    def to_original(self, z):
        return z * self.scale_ + self.mean_


@pytest.mark.slow
def test_the_embedded_corpus_exports_them_and_the_bayes_agent_walks_with_bc(tmp_path):
    """On the embedded corpus (its plant: hurt players go for the nearest health) the model
    stage exports ppm and bc for synth1, the bot's loader reads them beside the warehouse's
    prototypes, bc has learned the plant's sign, and the bayes agent with ``bc`` as its
    P(s'|s) walks the map's graph, asking the model once per waypoint it enters."""
    import stages
    from pipeline.context import read_table
    from pipeline.executor import ExecutorSpec
    from pipeline.params import REPO_PARAMS
    from pipeline.runner import RunOptions, Runner
    from stages.client.knowledge import beside_model
    from stages.learn.next_waypoint import FEATURES

    wh = tmp_path / "wh"
    opts = RunOptions(warehouse=wh, params_file=REPO_PARAMS, quiet=True,
                      executor=ExecutorSpec("process", 2, cold_start_s=0))
    Runner(stages.STAGES, opts, echo=lambda s: None,
           default_corpus=stages.default_corpus).run(["model"], embedded=True)
    version = wh / "model" / (wh / "model" / "latest").read_text().strip()
    k = beside_model(version / "synth1")
    nw = k.model.next_waypoint
    assert nw is not None and nw.models == ("ppm", "bc")
    assert nw.bc.coef_[FEATURES.index("to_health_need")] > 0  # the plant's direction
    assert k.state_ids.tolist() == list(range(len(k.state_ids)))
    graph_v = wh / "graph" / (wh / "graph" / "latest").read_text().strip()
    e = pl.from_arrow(read_table(graph_v, "edges")).filter(pl.col("map") == "synth1")
    g = Graph(e["src"].to_numpy(), e["dst"].to_numpy(), e["length"].to_numpy(), k.waypoints)
    asked = []

    class Spy:
        def distribution(self, *a, **kw):
            out = nw.distribution(*a, **kw)
            asked.append((a[1][-1], out[0]))
            return out

    space = _Space(k.state_scale)
    start = int(e["src"][0])
    agent = BayesAgent(k.model.policy, k.primitives, space, k.state_coords, g,
                       np.random.default_rng(0), k.waypoints[start], 64.0, Spy(), "bc")
    node, path = start, [start]
    for _ in range(1200):  # two minutes of frames
        node = agent.step(node, 0, -1, {"health": 40, "armor": 0, "inventory": [], "has_weapon": False})
        if node != path[-1]:
            path.append(node)
    assert len(set(path)) >= 10, path  # it walks, it does not stand
    assert len(asked) == len(path)  # one question per waypoint entered
    assert all(0 <= n < g.n for n in path)


def test_an_artifact_fitted_on_other_features_is_refused(exported):
    """bc's coefficients are positional: a saved feature list other than FEATURES is an error."""

    nw = exported[2].next_waypoint
    arrays, meta = nw.to_arrays(), nw.to_meta()
    again = NextWaypoint.from_arrays(arrays, meta)
    assert np.array_equal(again.bc.coef_, nw.bc.coef_)
    with pytest.raises(ValueError, match="features"):
        NextWaypoint.from_arrays(arrays, {**meta, "features": meta["features"][::-1]})



def test_the_artifact_keeps_ppms_counts_not_its_moves(exported):
    """The saved ppm is its count tables (rows per distinct history, review2 #5): no training
    move is stored, a reload predicts as the fit does, and model 7's moves still load."""
    t, g, m = exported
    nw, steps, _ctx = evaluate_fit(t, g)
    arrays = nw.to_arrays()
    assert not any(k in arrays for k in ("nw_h1", "nw_dst"))
    counted = sum(len(v) for k, v in arrays.items() if k.endswith("_counts"))
    assert counted < nw.ppm.moves_.height  # 4 orders' tables against 160 moves
    old = {k: v for k, v in arrays.items() if not k.startswith(("nw_hw", "nw_hh"))}
    old |= {f"nw_{c}": nw.ppm.moves_[c].fill_null(-1).to_numpy() for c in ("h1", "h2", "h3", "h4", "dst")}
    for loaded in (m.next_waypoint, NextWaypoint.from_arrays(old, nw.to_meta())):
        mine, theirs = loaded.ppm.predict_proba(steps), nw.ppm.predict_proba(steps)
        assert np.allclose(mine["p"].to_numpy(), theirs["p"].to_numpy())


def test_a_forward_fallback_to_the_graph_is_redrawn_when_the_state_changes():
    """Where the forward model draws nothing, the agent takes the graph's P(s'|s), and, as in
    graph mode, draws again when its state changes on the same waypoint (review2 #24)."""
    asked = []

    class Policy:
        def next_state(self, s, rng):
            asked.append(s)
            return s, False

        def action(self, s, sub, prev, rng):
            return 0, False

    class Nothing:
        models = ("ppm",)

        def distribution(self, *a, **k):
            return np.zeros(0, np.int64), np.zeros(0)

    xyz = np.array([[0.0, 0, 0], [100.0, 0, 0]])
    centers = np.array([[0.0, 0, 0, 0, 0], [0.0, 0, 0, 1, 0]])  # unarmed, armed
    agent = BayesAgent(Policy(), np.zeros((1, 5)), _Space(), centers, Graph(np.array([0]), np.array([1]),
                       np.array([100.0]), xyz), np.random.default_rng(0), xyz[0], 50.0, Nothing(), "ppm")
    for armed in (False, False, True, True):  # the same waypoint; the weapon changes the state
        agent.step(0, 0, 1, {"has_weapon": armed, "armor": 0})
    assert asked == [0, 1]


def test_a_format_2_artifact_loads_with_the_nearest_spot_alone(exported):
    """Format 2 saved ``nw_kinds`` (4, n), the nearest spot per kind, and no ``nw_spots``: it
    loads, answers as the first of format 3's nearest spots would with nothing taken, and
    ignores ``taken`` (which spot is the nearest it does not know)."""
    nw = exported[2].next_waypoint
    arrays = nw.to_arrays()
    assert arrays["nw_kinds"].shape == (4, 3, len(XY)) and arrays["nw_spots"].shape == (4, 3, len(XY))
    old = {k: v for k, v in arrays.items() if k != "nw_spots"} | {"nw_kinds": arrays["nw_kinds"][:, 0]}
    two = NextWaypoint.from_arrays(old, nw.to_meta())
    hurt = HURT | {"inventory": ["Blaster"]}
    taken = hurt | {"taken": [("Health", 4, 1.0)]}
    _, p3 = nw.distribution("bc", [0, 1, 2], hurt, since_s=0.6)
    _, p2 = two.distribution("bc", [0, 1, 2], hurt, since_s=0.6)
    _, p2_taken = two.distribution("bc", [0, 1, 2], taken, since_s=0.6)
    np.testing.assert_allclose(p2, p3, rtol=1e-12)
    np.testing.assert_allclose(p2_taken, p2, rtol=1e-12)
    _, p3_taken = nw.distribution("bc", [0, 1, 2], taken, since_s=0.6)
    assert not np.allclose(p3_taken, p3, rtol=0, atol=1e-9)  # format 3 does read it
