"""Backoff smoothing on planted tables: hand-computed values, each level used when the one
above has no data, and never worse than the base on a process without structure."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from stages.evaluation import bootstrap as B
from stages.evaluation import sequences
from stages.learn import kernel as K
from stages.learn.graph_tables import build_tables, policy_from
from stages.learn.smoothing import fit_alpha, smooth
from stages.learn.tables_prob import Smoothing, transition_table


def support():
    # two histories over three values; base (0.5, 0.3, 0.2) for both
    return pl.DataFrame({"h": [0, 0, 0, 1, 1, 1], "w": [0, 1, 2, 0, 1, 2],
                         "base": [0.5, 0.3, 0.2] * 2})


COUNTS = pl.DataFrame({"h": [0, 0], "w": [0, 2], "count": [3, 1]})   # history 1: no data


def test_dirichlet_matches_hand_computed_values():
    out = smooth(support(), COUNTS, ["h"], "w", "dirichlet", alpha=2.0).sort("h", "w")
    # (c + 2 b) / (4 + 2): (3 + 1) / 6, (0 + .6) / 6, (1 + .4) / 6; history 1 is its base
    assert out["prob"].to_list() == pytest.approx([4 / 6, 0.6 / 6, 1.4 / 6, 0.5, 0.3, 0.2])


def test_witten_bell_matches_hand_computed_values():
    out = smooth(support(), COUNTS, ["h"], "w", "witten_bell").sort("h", "w")
    # T(h=0) = 2 distinct values: (c + 2 b) / (4 + 2), the same numbers as alpha = 2 above
    assert out["prob"].to_list() == pytest.approx([4 / 6, 0.6 / 6, 1.4 / 6, 0.5, 0.3, 0.2])
    three = pl.DataFrame({"h": [0, 0, 0], "w": [0, 1, 2], "count": [1, 1, 2]})
    out = smooth(support(), three, ["h"], "w", "witten_bell").sort("h", "w")
    assert out.filter(pl.col("h") == 0)["prob"].to_list() == pytest.approx(
        [(1 + 1.5) / 7, (1 + 0.9) / 7, (2 + 0.6) / 7])   # T = 3: (c + 3 b) / (4 + 3)


def test_counts_outside_the_support_are_refused():
    with pytest.raises(ValueError, match="outside the support"):
        smooth(support(), pl.DataFrame({"h": [0], "w": [9], "count": [1]}), ["h"], "w")


def corridor_rows(n_demos: int = 3):
    """Living frames walking 0..5 and back, state = waypoint // 2, primitive by direction."""
    rows = []
    for d in range(n_demos):
        path = list(range(6)) + list(range(4, -1, -1))
        for i, w in enumerate(path):
            rows.append({"demo_id": f"d{d}", "client": 0, "frame": i, "map": "m", "segment": d,
                         "alive": True, "waypoint": w, "situation": 0, "state": w // 2,
                         "primitive": 0 if i < 5 else 1})
    return pl.DataFrame(rows)


def protos(n, spacing):
    return pl.DataFrame({"map": ["m"] * n, "id": list(range(n)), "x": [spacing * i for i in range(n)],
                         "y": [0.0] * n, "z": [0.0] * n})


def test_each_backoff_level_is_used_exactly_when_the_levels_above_have_no_data():
    wp = protos(6, 100.0).rename({"id": "waypoint"})
    st = protos(4, 200.0).rename({"id": "state"}).with_columns(has_weapon=0.0, armor=0.0)
    t = {k: pl.from_arrow(v) for k, v in build_tables(
        corridor_rows(), wp, st, smoothing=Smoothing("dirichlet", 1.0), n_primitives=4).items()}
    prior = t["action_prior"].sort("primitive")["prob"].to_numpy()
    # P(a): primitives 2 and 3 never seen get only the uniform share alpha / k / (n + alpha)
    n = t["action_prior"]["count"].sum()
    assert prior[2] == pytest.approx(1.0 / 4 / (n + 1.0)) == prior[3]
    # P(a | s) of state 3, never seen, is exactly P(a); a seen state mixes its counts in
    gs = t["action_given_state"]
    assert gs.filter(pl.col("state") == 3).sort("primitive")["prob"].to_numpy() == pytest.approx(prior)
    assert gs.filter(pl.col("state") == 0).sort("primitive")["prob"].to_numpy() != pytest.approx(prior)
    # P(a | a_prev) has a row for every a_prev; for a_prev 3, never seen, it is P(a)
    gp = t["action_given_prev"]
    assert sorted(set(gp["prev_primitive"].to_list())) == [0, 1, 2, 3]
    assert gp.filter(pl.col("prev_primitive") == 3).sort("primitive")["prob"].to_numpy() == \
        pytest.approx(prior)
    # P(s' | s, a) of a pair never seen is P(s' | s) in the policy
    policy = policy_from(t, st, n_primitives=4)
    e = np.flatnonzero(policy.edge_src_ == 2)
    assert policy.forward_[e, 3] == pytest.approx(policy.transition_[2, policy.edge_dst_[e]])
    # P(next waypoint | current) of a waypoint never left is the kernel's own row
    wt = t["waypoint_transitions"]
    assert (wt.filter(pl.col("count") == 0)["prob"].to_numpy()
            <= wt.filter(pl.col("count") == 0)["base"].to_numpy() + 1e-12).all()


def test_the_fitted_alpha_trusts_counts_of_structure_and_the_base_without():
    sup = pl.DataFrame({"h": np.repeat(np.arange(20), 5), "w": np.tile(np.arange(5), 20),
                        "base": [0.2] * 100})
    rng = np.random.default_rng(0)
    h = rng.integers(0, 20, 4000)
    groups = rng.integers(0, 5, 4000)
    structured = pl.DataFrame({"group": groups, "h": h, "w": h % 5})   # w fixed by h
    noise = pl.DataFrame({"group": groups, "h": h, "w": rng.integers(0, 5, 4000)})  # w ~ base
    count = lambda df: df.group_by("group", "h", "w").agg(pl.len().alias("count"))  # noqa: E731
    a_struct, _ = fit_alpha(sup, count(structured), ["h"], "w")
    a_noise, _ = fit_alpha(sup, count(noise), ["h"], "w")
    assert a_struct <= 0.2 and a_noise >= 100


def kernel_walk(rng, xyz, tau, n_segments, steps, sup):
    """Moves drawn from the kernel itself: a process without structure beyond geometry."""
    rows = sup.group_by("src").agg("dst", "d")
    table = {r["src"]: (np.asarray(r["dst"]), np.exp(-np.asarray(r["d"]) / tau)) for r in rows.to_dicts()}
    out = []
    for seg in range(n_segments):
        node = int(rng.integers(len(xyz)))
        for _ in range(steps):
            dst, w = table[node]
            nxt = int(dst[rng.choice(len(dst), p=w / w.sum())])
            out.append({"segment": seg, "group": f"g{seg % 6}", "src": node, "dst": nxt, "prev": None})
            node = nxt
    return pl.DataFrame(out)


def test_on_a_process_without_structure_smoothing_costs_nothing_beyond_noise():
    rng = np.random.default_rng(4)
    g = np.stack(np.meshgrid(np.arange(12), np.arange(12)), -1).reshape(-1, 2) * 64.0
    xyz = np.c_[g, np.zeros(len(g))]
    sup = K.support(xyz, 100.0)
    train = kernel_walk(rng, xyz, 40.0, 30, 60, sup)
    test = kernel_walk(rng, xyz, 40.0, 30, 60, sup)
    table, info = transition_table(train.select("group", "segment", "prev", "src", "dst"), xyz,
                                   Smoothing())
    assert info["tau"] == pytest.approx(40.0, rel=0.15)    # tau's maximum likelihood recovers it
    steps = test.select("segment", "prev", "src", "dst")
    models = sequences.baseline_models(table, pl.DataFrame({"id": list(range(len(xyz))),
                                                            "visits": [1] * len(xyz)}))
    per = {m: sequences.per_segment(sequences.score(models[m], ["src"], steps, len(xyz), 1e-3))
           .sort("segment") for m in ("graph", "kernel")}
    w = B.weights(per["graph"].height, 1000, 0, "test")
    diff = B.ratio_replicates(w, per["graph"]["bits"].to_numpy() - per["kernel"]["bits"].to_numpy(),
                              per["graph"]["steps"].to_numpy())
    lo, hi = B.interval(diff)
    graph = per["graph"]["bits"].sum() / per["graph"]["steps"].sum()
    kern = per["kernel"]["bits"].sum() / per["kernel"]["steps"].sum()
    assert lo <= 0.0                       # never worse than the base beyond its interval
    assert graph - kern < (hi - lo) / 2 + 0.02


def test_frozen_smoothing_and_policy_only_tables_repeat_the_full_build():
    """eq. 4's inner folds build just the policy's tables with the alphas the full
    build fitted: on the same rows that must give exactly the full build's tables."""
    from stages.learn.graph_tables import POLICY_TABLES

    wp = protos(6, 100.0).rename({"id": "waypoint"})
    st = protos(4, 200.0).rename({"id": "state"}).with_columns(has_weapon=0.0, armor=0.0)
    rows = pl.concat([corridor_rows().with_columns(demo_id=pl.lit(f"d{i}")) for i in range(3)])
    full = {k: pl.from_arrow(v) for k, v in build_tables(rows, wp, st, n_primitives=4).items()}
    fitted = full["smoothing"]
    assert (fitted["method"] == "dirichlet").all() and (fitted["alpha"] > 0).all()  # 3 demos: fitted
    frozen = Smoothing().frozen(fitted)
    assert frozen.for_table("forward") == Smoothing("dirichlet", fitted.filter(
        pl.col("table") == "forward")["alpha"][0])
    part = {k: pl.from_arrow(v) for k, v in build_tables(rows, wp, st, smoothing=frozen,
                                                         n_primitives=4, policy_only=True).items()}
    assert set(part) == {*POLICY_TABLES, "smoothing"}
    for name in POLICY_TABLES:
        assert part[name].equals(full[name]), name
    assert part["smoothing"]["loo_nll"].is_null().all()  # no leave-one-out search ran


def test_leave_one_out_groups_are_demos_from_three_on_else_minutes():
    from stages.learn.tables_prob import CHUNK_FRAMES, with_groups

    def frames(demos: int) -> pl.DataFrame:
        n = 2 * CHUNK_FRAMES + 5  # one segment per demo, over two minutes long
        return pl.DataFrame({"map": "m", "demo_id": np.repeat([f"d{i}" for i in range(demos)], n),
                             "client": 0, "segment": np.repeat(np.arange(demos), n),
                             "frame": np.tile(np.arange(n), demos)})

    three = with_groups(frames(3))
    assert three["group"].n_unique() == 3 and (three["group"] == three["demo_id"]).all()
    # two demos: one guess each way is too few to fit alpha on, so minutes of their segments
    two = with_groups(frames(2))
    assert sorted(two["group"].unique().to_list()) == ["0:0", "0:1", "0:2", "1:0", "1:1", "1:2"]
    one = with_groups(frames(1))
    assert sorted(one["group"].unique().to_list()) == ["0:0", "0:1", "0:2"]
