"""The CLI: every command documented with an example; bad input gets one line."""

from __future__ import annotations

import dataclasses
import json

import pytest
from typer.testing import CliRunner

import stages
from pipeline.cli import app
from pipeline.params import REPO_PARAMS, field_types, to_toml

runner = CliRunner()
COMMANDS = ["run", "status", "view", "gc", "synth", "params", "play", "export"]


@pytest.mark.parametrize("cmd", COMMANDS)
def test_every_command_has_help_with_an_example(cmd):
    res = runner.invoke(app, [cmd, "--help"])
    assert res.exit_code == 0
    assert "Example:" in res.output


def one_line_error(args, tmp_path, match):
    res = runner.invoke(app, args + ["--warehouse", str(tmp_path / "wh")])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    assert match in lines[0]
    assert "Traceback" not in res.output


def first_int_param():
    for st in stages.STAGES:
        for name, hint in field_types(st.params).items():
            if hint is int:
                return st.name, name
    pytest.skip("no integer parameter declared")


def test_bad_inputs_get_one_line(tmp_path):
    (tmp_path / "empty").mkdir()
    one_line_error(["run", "nosuchstage", "--corpus", str(tmp_path)], tmp_path, "unknown stage 'nosuchstage'")
    one_line_error(["run", "--corpus", str(tmp_path / "missing")], tmp_path, "does not exist")
    one_line_error(["run", "--corpus", str(tmp_path / "empty")], tmp_path, "holds no demos")
    one_line_error(["run", "--corpus", str(tmp_path / "empty"), "--set", "ingest.nope=1"], tmp_path,
                   "unknown parameter ingest.nope")
    stage, param = first_int_param()
    one_line_error(["run", "--corpus", str(tmp_path / "empty"), "--set", f"{stage}.{param}=many"], tmp_path,
                   f"{stage}.{param}: expected an integer")
    one_line_error(["run", "--set", "oops"], tmp_path, "expected STAGE.PARAM=VALUE")
    one_line_error(["view", "cluster"], tmp_path, "no recording of cluster")


def test_play_bad_inputs_get_one_line(tmp_path):
    def one_line(args, match):
        res = runner.invoke(app, ["play", *args])
        lines = [ln for ln in res.output.splitlines() if ln.strip()]
        assert res.exit_code == 2 and len(lines) == 1 and match in lines[0], res.output

    one_line([str(tmp_path), "--server", "localhost:99999"], "expected HOST:PORT")
    one_line([str(tmp_path), "--seconds", "0"], "--seconds must be > 0")
    one_line([str(tmp_path / "nope")], "not a model folder")


def test_params_toml_lists_every_default():
    """The repo's params.toml is the defaults, so editing it is the way to change one."""
    assert REPO_PARAMS.read_text() == to_toml(stages.STAGES)


def test_params_command_prints_effective_params():
    res = runner.invoke(app, ["params"])
    assert res.exit_code == 0
    data = json.loads(res.output)
    assert list(data) == [s.name for s in stages.STAGES]
    for st in stages.STAGES:
        assert set(data[st.name]) == {f.name for f in dataclasses.fields(st.params)}


def test_status_json_on_an_empty_warehouse(tmp_path):
    res = runner.invoke(app, ["status", "--json", "--warehouse", str(tmp_path / "wh")])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert [s["name"] for s in data["stages"]] == [s.name for s in stages.STAGES]
    assert {s["state"] for s in data["stages"]} == {"missing"}


def test_verify_reaches_status_and_run(tmp_path, monkeypatch):
    """``--verify`` (hash every file checked) is the runner's option, off by default."""
    import pipeline.runner
    import pipeline.status

    seen: list[tuple[str, bool]] = []
    monkeypatch.setattr(pipeline.status, "status", lambda r: seen.append(("status", r.opts.verify))
                        or {"warehouse": "", "corpus": None, "stages": []})
    monkeypatch.setattr(pipeline.runner.Runner, "run",
                        lambda self, targets, embedded=False: seen.append(("run", self.opts.verify)) or [])
    wh = ["--warehouse", str(tmp_path / "wh")]
    for args in (["status", "--json"], ["status", "--json", "--verify"], ["run"], ["run", "--verify"]):
        assert runner.invoke(app, args + wh).exit_code == 0
    assert seen == [("status", False), ("status", True), ("run", False), ("run", True)]
