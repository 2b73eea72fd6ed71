"""The real pipeline run by the tests: a quiet runner, and the check of every recording."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import stages
from pipeline.executor import ExecutorSpec
from pipeline.params import REPO_PARAMS
from pipeline.runner import RunOptions, Runner
from pipeline.status import status

#: what a run that names no stage runs (opt-in stages, the arena, only when named)
DEFAULT = tuple(s for s in stages.STAGES if s.default)


# (a pool for every batch of more than one job, as small as the test corpora are)
def runner(wh: Path, corpus: Path, sets=(), executor=ExecutorSpec("process", 2, cold_start_s=0)) -> Runner:
    opts = RunOptions(warehouse=wh, corpus=corpus, sets=tuple(sets), params_file=REPO_PARAMS,
                      quiet=True, executor=executor)
    return Runner(stages.STAGES, opts, echo=lambda s: None)


def assert_recordings_ok(wh: Path, corpus: Path) -> None:
    """Every stage wrote a recording that rerun's own checker loads, and none failed.

    A failed recording is only a warning in a user's run (the tables stand), so
    this is where a rerun-sdk change that breaks a view is caught.
    """
    st = [s for s in status(runner(wh, corpus))["stages"] if s["state"] != "missing"]
    assert {s["name"] for s in st} >= {s.name for s in DEFAULT}
    rerun = Path(sys.executable).with_name("rerun")
    for s in st:
        m = json.loads((Path(s["path"]) / "manifest.json").read_text())
        warnings = m["warnings"] + m["recording_warnings"]
        assert not [w for w in warnings if w.startswith("recording failed")], (s["name"], warnings)
        assert s["recording"] and Path(s["recording"]).is_file(), s["name"]
        res = subprocess.run([str(rerun), "rrd", "verify", s["recording"]], capture_output=True,
                             text=True, timeout=120)
        assert res.returncode == 0, (s["name"], res.stdout, res.stderr)
    assert Path(next(s for s in st if s["name"] == "evaluate")["report"]).is_file()
