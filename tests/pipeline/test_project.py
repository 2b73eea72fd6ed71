"""The project hook: the framework's CLI runs whichever project declares itself, here the toy."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from importlib.metadata import EntryPoint
from pathlib import Path

import pytest

import pipeline.project as P
from pipeline.errors import PipelineError

from . import toy

REPO = Path(__file__).resolve().parents[2]


def cli(*args: str, project: str = "tests.pipeline.toy", code: str | None = None):
    env = {**os.environ, "PYTHONPATH": str(REPO), P.ENV: project}
    cmd = [sys.executable, "-c", code] if code else [sys.executable, "-m", "pipeline", *args]
    return subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)


def pyproject(tmp_path: Path, entries: dict[str, str]) -> Path:
    lines = ['[project.entry-points."pipeline.project"]', *(f'{k} = "{v}"' for k, v in entries.items())]
    (tmp_path / "pyproject.toml").write_text("[project]\nname = 'x'\n\n" + "\n".join(lines) + "\n")
    return tmp_path / "pyproject.toml"


def test_the_environment_then_the_entry_point_then_the_source_names_the_project(tmp_path, monkeypatch):
    monkeypatch.delenv(P.ENV, raising=False)
    source = pyproject(tmp_path, {"src": "from_source"})
    monkeypatch.setattr(P, "entry_points", lambda group: [])
    assert P.declared(source) == "from_source"
    assert P.declared(tmp_path / "missing.toml") is None
    installed = [EntryPoint("inst", "from_metadata", P.GROUP)]
    monkeypatch.setattr(P, "entry_points", lambda group: installed if group == P.GROUP else [])
    assert P.declared(source) == "from_metadata"
    monkeypatch.setenv(P.ENV, "from_env")
    assert P.declared(source) == "from_env"


def test_two_declared_projects_or_none_get_one_line(tmp_path, monkeypatch):
    monkeypatch.delenv(P.ENV, raising=False)
    monkeypatch.setattr(P, "entry_points", lambda group: [])
    with pytest.raises(PipelineError, match="several projects"):
        P.declared(pyproject(tmp_path, {"a": "one", "b": "two"}))
    monkeypatch.setattr(P, "SOURCE_PYPROJECT", tmp_path / "missing.toml")
    monkeypatch.setattr(P, "declared", lambda: None)
    with pytest.raises(PipelineError, match="no project"):
        P.load_project()
    with pytest.raises(PipelineError, match="has no STAGES"):
        P.load_project("pipeline.errors")


def test_the_repo_declares_its_stages_package(monkeypatch):
    """A fresh clone's install gets the entry point from here; a stale install reads it too."""
    monkeypatch.delenv(P.ENV, raising=False)
    monkeypatch.setattr(P, "entry_points", lambda group: [])
    assert P.declared(REPO / "pyproject.toml") == "stages"


def test_the_cli_runs_the_toy_project_without_importing_ours(tmp_path):
    res = cli(code="import sys, pipeline.cli; print(sorted(m for m in sys.modules if m.split('.')[0] == 'stages'))")
    assert res.returncode == 0 and res.stdout.strip() == "[]", res.stderr
    helped = cli("--help")
    assert helped.returncode == 0 and "Toy numbers, summed." in helped.stdout
    assert "hello" in helped.stdout and "synth" not in helped.stdout and "Quake" not in helped.stdout
    assert cli("hello", "--name", "you").stdout == "hello you\n"
    wh, none = str(tmp_path / "wh"), tmp_path / "none.toml"
    none.write_text("")  # the repo's params.toml sets our stages, not the toy's
    ran = cli("run", "--embedded", "--warehouse", wh, "--quiet", "--params", str(none))
    assert ran.returncode == 0, ran.stderr
    assert ran.stdout.strip().endswith(f"3 ran, 0 cached; warehouse {wh}")
    assert (tmp_path / "wh" / "_synth" / "f3.txt").is_file()  # the toy's default_corpus wrote it
    status = json.loads(cli("status", "--json", "--warehouse", wh).stdout)
    assert [s["name"] for s in status["stages"]] == [s.name for s in toy.STAGES]
    assert all(s["version"] and s["tables"] for s in status["stages"])  # the toy's run, found
    params = json.loads(cli("params", "--params", str(none)).stdout)
    assert params["scale"] == {"factor": 2.0, "seed": 0}


def test_an_unknown_project_is_an_error_not_a_silent_fallback():
    res = cli("run", project="no_such_project_module")
    assert res.returncode != 0 and "no_such_project_module" in res.stderr
