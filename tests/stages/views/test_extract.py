"""The extract view: action vectors over time and the primitive centroids."""

from __future__ import annotations

from tests.helpers.views import DEMO_A, DEMO_B, extract_tables, record


def test_extract_view(tmp_path):
    from stages.views import extract

    s = record(tmp_path, "extract", {"extract": extract_tables()}, extract.log, max_trajectories=1)
    a = DEMO_A[:8]
    for name in ("yaw", "pitch"):
        assert s[f"/plots/turn/{a}/c0/{name}"]["rows"] == 30
    for name in ("forward", "side", "up"):
        assert s[f"/plots/move/{a}/c0/{name}"]["rows"] == 30
    assert s[f"/plots/primitive/{a}/c0"]["rows"] == 30
    assert s[f"/space/now/{a}/c0"]["timelines"] == {"frame", "time"}
    assert not any(DEMO_B[:8] in k for k in s)           # only the longest trajectory
    assert s["/space/actions"]["instances"]["Points3D:positions"] == 40
    assert s["/space/primitives"]["instances"]["Points3D:positions"] == 3
