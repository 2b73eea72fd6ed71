"""Which P(s'|s) the held-out Table 1's bayes agent walks with (review2 #1)."""

import numpy as np

from stages.evaluation.fold import forward_model
from stages.learn.next_waypoint import NextWaypoint


def _nw(with_bc: bool) -> NextWaypoint:
    # ``models`` reads only whether bc was fitted; the rest is not asked here
    return NextWaypoint(None, object() if with_bc else None, np.zeros((0, 3)), np.zeros((4, 0)),
                        [], np.zeros((0, 0)))


def test_a_fold_without_bc_falls_back_to_the_graph_not_a_crash():
    assert forward_model("bc", _nw(False)) == "graph"  # fit_bc found no choice: no bc
    assert forward_model("ppm", _nw(False)) == "ppm"
    assert forward_model("bc", _nw(True)) == "bc"
    assert forward_model("ppm", None) == "graph"  # no held-out step: nothing fitted
    assert forward_model("graph", _nw(True)) == "graph"
