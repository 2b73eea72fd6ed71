"""The evaluate view: metric bars, Table-1 runs and the report."""

from __future__ import annotations

from pipeline.recording import Recording, summary
from pipeline.testing import MemoryContext
from tests.helpers.views import DEMO_A, _conform_all


def test_evaluate_view(tmp_path):
    from schemas import evaluate as V
    from stages.views import evaluate

    metrics = _conform_all({
        "map": ["q2dm1"] * 3, "test_demo": ["all"] * 3,
        "metric": ["next_waypoint_nll"] * 2 + ["table1_solved"],
        "model": ["graph", "uniform", "potential_field"], "value": [1.5, 3.0, 0.5],
        "steps": [100, 100, 8]}, V.METRICS)
    # task 0 from SP1-SP4, and from the human's own start (spawn 0) with its paths; and the
    # paper protocol's bot for the same task, failed from SP1
    runs = _conform_all({
        "map": ["q2dm1"] * 6, "test_demo": [DEMO_A] * 6, "model": ["potential_field"] * 6,
        "task": [0] * 6, "spawn": [1, 2, 3, 4, 0, 1], "start": [0, 1, 2, 3, 0, 1],
        "goals": [[2, 3]] * 6, "goals_reached": [2, 2, 1, 0, 2, 0],
        "solved": [True, True, False, False, True, False],
        "time_s": [12.34, 20.0, None, None, 9.0, None],
        "human_s": [10.0] * 6, "moves": [5, 8, 40, 40, 4, 90],
        "path": [None] * 4 + [[0, 1, 2, 3], [1, 0, 1, 0]],
        "human_path": [None] * 4 + [[0, 2, 3], [0, 1, 3]],
        "protocol": ["held_out"] * 5 + ["paper"]}, V.RUNS)
    wps = _conform_all({"map": ["q2dm1"] * 7, "test_demo": [DEMO_A] * 4 + ["paper"] * 3,
                        "waypoint": [0, 1, 2, 3, 0, 1, 3],
                        "x": [0.0, 100, 200, 300, 0, 90, 310], "y": [0.0] * 7, "z": [0.0] * 7},
                       V.WAYPOINTS)
    # the failed task's field, in its two situations, at the paper protocol's waypoints
    pots = _conform_all({"map": ["q2dm1"] * 6, "task": [0] * 6, "situation": [0, 0, 0, 1, 1, 1],
                         "waypoint": [0, 1, 3] * 2,
                         "potential": [1.0, 2.0, 5.0, 3.0, 2.0, 1.0]}, V.POTENTIALS)
    report = tmp_path / "ev"
    report.mkdir()
    (report / "report.md").write_text("# report\n")
    rec = Recording.create("evaluate", tmp_path / "rec")
    evaluate.log(MemoryContext({"evaluate": {"metrics": metrics, "runs": runs, "waypoints": wps,
                                             "potentials": pots}},
                               files={"evaluate": report}), rec, None)
    s = summary(rec.save())
    run = f"/world/q2dm1/runs/{DEMO_A[:8]}/potential_field/t0"
    assert s[f"{run}/path"]["instances"]["LineStrips3D:strips"] == 1
    assert s[f"{run}/goals"]["instances"]["Points3D:positions"] == 2
    assert s[f"/world/q2dm1/folds/{DEMO_A[:8]}/waypoints"]["instances"]["Points3D:positions"] == 4
    # the paper protocol's failed run, on the paper protocol's own waypoints
    assert s["/world/q2dm1/paper/potential_field/t0s1/path"]["instances"]["LineStrips3D:strips"] == 1
    assert s["/world/q2dm1/folds/paper/waypoints"]["instances"]["Points3D:positions"] == 3
    # and the field it followed, per situation, one point per waypoint
    for sit in (0, 1):
        assert s[f"/world/q2dm1/paper/fields/t0/s{sit}"]["instances"]["Points3D:positions"] == 3
    assert {k for k in s if k.startswith("/bars/")} == {
        "/bars/q2dm1/next_waypoint_nll/graph", "/bars/q2dm1/next_waypoint_nll/uniform",
        "/bars/q2dm1/table1_solved/potential_field"}
    assert "/docs/report" in s and "/docs/table1/q2dm1" in s
    text = evaluate.table1(__import__("polars").from_arrow(runs), "q2dm1")
    assert "| own | SP1 | SP2 | SP3 | SP4 | human |" in text
    assert "| held_out | potential_field |" in text and "| paper | potential_field |" in text
    assert "| 9.0 | 12.3 | 20.0 | - | - | 10.0 |" in text and "solved: 50% of 6 runs" in text
