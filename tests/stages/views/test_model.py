"""The model view: potential fields, forces, agent runs against the human patterns."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa

from pipeline.recording import Recording, summary
from pipeline.testing import MemoryContext
from tests.helpers.params import PARAMS
from tests.helpers.views import DEMO_A, _conform_all, graph_tables


def model_inputs(tmp_path: Path) -> tuple[dict, Path]:
    """Graph tables of the square plus one pattern 0->1->2->3 in situation 0, and the
    model stage's own run on them (its artifacts written to ``tmp_path``)."""
    from schemas import graph as G
    from stages import STAGES

    g = graph_tables()
    g["patterns"] = _conform_all({"map": ["q2dm1"] * 4, "pattern": [0] * 4, "situation": [0] * 4,
                                  "step": [0, 1, 2, 3], "waypoint": [0, 1, 2, 3],
                                  "demo_id": [DEMO_A] * 4, "client": [0] * 4, "segment": [0] * 4,
                                  "frame": [0, 5, 10, 15], "ends_in_change": [True] * 4}, G.PATTERNS)
    g["forward"] = _conform_all({"map": ["q2dm1"] * 2, "state": [0, 1], "primitive": [0, 0],
                                 "next_state": [1, 2], "count": [1, 1], "prob": [1.0, 1.0]}, G.FORWARD)
    g["action_given_state"] = _conform_all({"map": ["q2dm1"] * 2, "state": [0, 1],
                                            "primitive": [0, 0], "count": [1, 1],
                                            "prob": [1.0, 1.0]}, G.ACTION_GIVEN_STATE)
    g["action_given_prev"] = _conform_all({"map": ["q2dm1"], "prev_primitive": [0], "primitive": [0],
                                           "count": [1], "prob": [1.0]}, G.ACTION_GIVEN_PREV)
    g["action_prior"] = _conform_all({"map": ["q2dm1"], "primitive": [0], "count": [1],
                                      "prob": [1.0]}, G.ACTION_PRIOR)
    from schemas import cluster as C

    cl = {name: C.TABLES[name].empty_table() for name in ("states", "situations", "assignments")}
    prims = pa.table({"primitive": pa.array([0], pa.int32())})
    ctx = MemoryContext({"graph": g, "cluster": cl, "extract": {"primitives": prims}})
    model = next(st for st in STAGES if st.name == "model")  # the stage, through its registry
    out = model.run(ctx, PARAMS["model"])
    folder = tmp_path / "model"
    for rel, data in ctx.written.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_bytes(data)
    return {"graph": g, "model": dict(out)}, folder


def test_model_view(tmp_path):
    from stages.views import model

    tabs, folder = model_inputs(tmp_path)
    rec = Recording.create("model", tmp_path / "rec")
    model.log(MemoryContext(tabs, files={"model": folder}), rec, PARAMS["model"])
    s = summary(rec.save())
    n_sit = tabs["model"]["forces"].column("situation").to_numpy()
    assert 0 in n_sit
    assert s["/world/q2dm1/field/s0/potential"]["instances"]["Points3D:positions"] == 5
    assert s["/world/q2dm1/graph"]["instances"]["LineStrips3D:strips"] == 5
    human = s["/world/q2dm1/runs/p0/human"]
    assert human["rows"] == 4 and human["timelines"] == {"frame", "time"}
    # one colour and radius for the run's points, sent once (``Recording.point_style``)
    assert human["static_rows"] == 1 and human["instances"]["Points3D:colors"] == 1
    assert human["instances"]["Points3D:positions"] == 4
    # the agent's walk is replayed by the stage's own goal_reach: same number of moves
    steps = tabs["model"]["goal_reach"].column("steps").to_pylist()[0]
    assert s["/world/q2dm1/runs/p0/bot"]["rows"] == steps + 1
