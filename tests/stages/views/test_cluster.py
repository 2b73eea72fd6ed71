"""The cluster view: data under the prototypes, wins, the quantization history."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from tests.helpers.views import cluster_tables, record


def test_cluster_view(tmp_path):
    from stages.views import cluster

    tabs = cluster_tables()
    hist = pa.table({"map": ["q2dm1"] * 5, "kind": ["waypoints"] * 5, "epoch": list(range(5)),
                     "quantization_error": [900.0, 500, 420, 410, 405]})
    s = record(tmp_path, "cluster", {"cluster": {**tabs, "history": hist}}, cluster.log)
    data = s["/world/q2dm1/data"]
    assert data["static_rows"] == 1 and data["instances"]["Points3D:positions"] == 120
    assert s["/world/base1/data"]["instances"]["Points3D:positions"] == 10
    assert s["/world/q2dm1/waypoints"]["instances"]["Points3D:positions"] == 4
    assert s["/world/q2dm1/states"]["instances"]["Points3D:positions"] == 3
    assert "/bars/situations/q2dm1" in s and "/docs/situations/q2dm1" in s
    assert s["/plots/quantization/q2dm1/waypoints"]["rows"] == 5
    # bounded: 120 positions thinned to 50
    s = record(tmp_path / "b", "cluster", {"cluster": tabs}, cluster.log, max_points=50)
    assert s["/world/q2dm1/data"]["instances"]["Points3D:positions"] == 50
    assert not any(k.startswith("/plots/quantization") for k in s)


def test_win_radii_monotone():
    from stages.views.cluster import win_radii

    r = win_radii(np.array([0, 1, 4, 100]), 6.0, 28.0)
    assert r[0] == pytest.approx(6.0) and r[-1] == pytest.approx(28.0)
    assert np.all(np.diff(r) > 0)
    assert r[2] == pytest.approx(6.0 + 22.0 * 2 / 10)       # sqrt(4) / sqrt(100)
