"""One fit path for prototypes: the cluster stage and the evaluate refits agree exactly."""

from __future__ import annotations

import numpy as np
import polars as pl

from stages import cluster
from stages.evaluation import refit
from stages.learn.prototypes import auto_waypoints
from stages.learn.spaces import SituationSpace, StateSpace
from tests.helpers.cluster import run, square_loop, states_table


def test_auto_waypoint_count():
    p = cluster.Params()
    rng = np.random.default_rng(0)
    big = rng.uniform(0, 64 * 40, size=(19000, 3))        # ~40^3 cells, data-limited
    assert auto_waypoints(big, p) == 1100          # min(cells, 1118) -> capped at 1100
    line = np.c_[np.linspace(0, 64 * 100 - 1, 19000), np.zeros((19000, 2))]
    assert auto_waypoints(line, p) == 100          # a 100-cell corridor: extent-limited
    few = rng.uniform(0, 6400, size=(170, 3))
    assert auto_waypoints(few, p) == 50            # ceil(170/17) = 10 -> floor of 50
    assert auto_waypoints(few, cluster.Params(waypoints=7)) == 7



def test_the_state_space_shares_one_scale_for_position():
    st = pl.DataFrame({"x": [0.0, 200.0], "y": [0.0, 0.0], "z": [0.0, 0.0],
                       "has_weapon": [False, True], "armor": [0, 100]})
    space = StateSpace().fit(st)
    # x spreads 100 around its mean, y and z not at all: the shared scale is sqrt(100^2 / 3)
    assert np.allclose(space.scale_, [100 / np.sqrt(3)] * 3 + [0.5, 50.0])
    z = space.transform(st)
    assert np.allclose(z[:, 3:], [[-1, -1], [1, 1]]) and np.allclose(space.to_original(z), space.raw(st))


def test_the_situation_space_has_one_column_per_fitted_item():
    fit = pl.DataFrame({"health": [100, 50], "armor": [0, 200],
                        "inventory": [["Railgun"], ["Shotgun", "Railgun"]]})
    space = SituationSpace(100.0).fit(fit)
    assert space.features_ == ["health", "armor", "Railgun", "Shotgun"]
    new = pl.DataFrame({"health": [25], "armor": [50], "inventory": [["BFG10K", "Shotgun"]]})
    # an item never seen in the fitted frames has no column: the space is the training one
    assert space.transform(new).tolist() == [[0.25, 0.5, 0.0, 1.0]]


def test_cluster_and_the_refit_fit_the_same_prototypes():
    rng = np.random.default_rng(1)
    pos = square_loop(300)
    st, ac = states_table(pos, armor=rng.integers(0, 3, len(pos)) * 50)
    small = dict(waypoints=12, situations=3, states=8)
    out, _ = run([(st, ac)], **small)
    spaces, results = refit.fit_map(pl.from_arrow(st), cluster.Params(**small))
    wp = out["waypoints"].select("x", "y", "z").to_numpy()
    assert np.array_equal(wp, results["waypoint"].centers.astype(wp.dtype))  # the table is float32
    states = out["states"].select("x", "y", "z", "has_weapon", "armor").to_numpy()
    assert np.allclose(states, spaces.states.to_original(results["state"].centers))
    assert out["assignments"]["state"].to_list() == results["state"].labels.tolist()


def test_distinct_rows_counts_what_unique_rows_counts():
    """The one-key count equals numpy's row-wise unique, on positions of a real scale (cells
    of 64 qu over +-4096 qu, negative included) and on columns whose ranges overflow one key."""
    from stages.learn.prototypes import distinct_rows

    rng = np.random.default_rng(5)
    cells = np.floor(rng.uniform(-4096, 4096, (50_000, 3)) / 64).astype(np.int64)
    cells = np.concatenate([cells, cells[:1000]])  # repeats
    assert distinct_rows(cells) == len(np.unique(cells, axis=0)) < len(cells)
    wide = np.array([[0, 2 ** 40], [2 ** 40, 0], [0, 2 ** 40], [-(2 ** 40), 5]], np.int64)
    assert distinct_rows(wide) == 3
    assert distinct_rows(np.empty((0, 3), np.int64)) == 0
