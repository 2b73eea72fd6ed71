"""The graph view: the waypoint graph's edges by probability, the state graph."""

from __future__ import annotations

import numpy as np

from tests.helpers.views import graph_tables, record


def test_graph_view(tmp_path):
    from stages.views import graph

    s = record(tmp_path, "graph", {"graph": graph_tables()}, graph.log, min_prob=0.15)
    assert s["/world/q2dm1/edges"]["instances"]["LineStrips3D:strips"] == 5
    assert s["/world/q2dm1/nodes"]["instances"]["Points3D:positions"] == 5
    g = s["/graph/q2dm1/states"]
    assert g["instances"]["GraphNodes:node_ids"] == 3
    assert g["instances"]["GraphEdges:edges"] == 3          # 0->2 has P = 0.1 < 0.15
    s = record(tmp_path / "b", "graph", {"graph": graph_tables()}, graph.log, max_edges=2)
    assert s["/world/q2dm1/edges"]["instances"]["LineStrips3D:strips"] == 2


def test_edge_style_orders_by_probability():
    from stages.views.graph import edge_style

    colors, radii = edge_style(np.array([0.0, 0.5, 1.0]))
    assert np.all(np.diff(-radii) > 0)                        # screen points, growing
    assert colors[-1].tolist() == [253, 231, 37]
    assert colors[0].sum() > np.array([68, 1, 84]).sum()     # ramp starts above the darkest
