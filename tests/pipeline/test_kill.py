"""SIGKILL in the middle of a stage leaves nothing a later run trusts."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from pipeline.context import read_table
from pipeline.layout import Warehouse

from .toy import write_corpus

REPO = Path(__file__).resolve().parents[2]

SCRIPT = textwrap.dedent("""
    import sys
    from pathlib import Path
    from pipeline.executor import ExecutorSpec
    from pipeline.runner import RunOptions, Runner
    from tests.pipeline.toy import STAGES
    opts = RunOptions(warehouse=Path(sys.argv[1]), corpus=Path(sys.argv[2]), quiet=True,
                      executor=ExecutorSpec("process", 1))
    Runner(STAGES, opts).run([])
""")


def run_toy(wh: Path, corpus: Path, env_extra: dict[str, str] | None = None) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO), **(env_extra or {})}
    return subprocess.Popen([sys.executable, "-c", SCRIPT, str(wh), str(corpus)], cwd=REPO, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def wait_for(pred, timeout=60.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return False


def tables(wh: Path) -> dict:
    w = Warehouse(wh)
    return {(s, t): read_table(w.version_dir(s, w.latest_version(s)), t)
            for s, t in (("load", "numbers"), ("scale", "scaled"), ("sum", "total"))}


@pytest.mark.slow
@pytest.mark.parametrize("where", ["TOY_SLOW_ITEMS", "TOY_SLOW_SCALE"])
def test_sigkill_mid_stage_then_rerun_equals_clean_run(tmp_path, where):
    corpus = write_corpus(tmp_path / "corpus", n=4)
    ref = run_toy(tmp_path / "ref", corpus)
    assert ref.wait(120) == 0, ref.stderr.read().decode()

    wh = tmp_path / "wh"
    proc = run_toy(wh, corpus, {where: "0.5" if where == "TOY_SLOW_ITEMS" else "30"})
    stage = "load" if where == "TOY_SLOW_ITEMS" else "scale"
    started = wait_for(lambda: any((wh / "_tmp").glob(f"{stage}-*")) if where == "TOY_SLOW_SCALE"
                       else len(list((wh / "_items").rglob("item.json"))) >= 1 if (wh / "_items").exists()
                       else False)
    assert started
    proc.send_signal(signal.SIGKILL)
    proc.wait(30)
    assert Warehouse(wh).latest_version("sum") is None  # nothing downstream was published
    again = run_toy(wh, corpus)
    assert again.wait(120) == 0, again.stderr.read().decode()
    got, want = tables(wh), tables(tmp_path / "ref")
    for k in want:
        assert got[k].equals(want[k]), k
    assert not any((wh / "_tmp").glob("*"))
