"""What the warehouse holds, stage by stage, and whether it is still current."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .errors import PipelineError
from .layout import Warehouse
from .manifest import read_manifest, verify
from .runner import Runner, read_state
from .versions import complete_version


def status(runner: Runner) -> dict[str, Any]:
    """``{"warehouse", "corpus", "stages": [{name, state, version, path, tables, recording, reason}]}``.

    ``state`` is ``fresh`` when the newest complete version is what a run with the
    current parameters and corpus would produce, ``stale`` when it is not, and
    ``missing`` when the stage never completed.
    """
    wh: Warehouse = runner.wh
    state = read_state(wh)
    corpus = runner.opts.corpus or (Path(state["corpus"]) if state.get("corpus") else None)
    try:
        expected = runner.planned(list(runner.stages), corpus) if corpus else {}
        plan_error = None
    except PipelineError as exc:
        expected, plan_error = {}, str(exc)
    try:
        stages = _stages(runner, expected, plan_error)
    finally:
        runner.hashes.save()
    return {"warehouse": str(wh.root), "corpus": str(corpus) if corpus else None, "stages": stages}


def _stages(runner: Runner, expected: dict[str, Any], plan_error: str | None) -> list[dict[str, Any]]:
    wh, hashes = runner.wh, runner.hashes
    stages = []
    for name, st in runner.stages.items():
        entry: dict[str, Any] = {"name": name, "state": "missing", "version": "", "path": "",
                                 "tables": {}, "recording": "", "reason": "never run"}
        latest = wh.latest_version(name)
        folder = wh.version_dir(name, latest) if latest else None
        m = read_manifest(folder) if folder else None
        if m is not None:
            problem = verify(folder, m, hashes)
            entry.update(version=m.version, path=str(folder), reason=problem or "up to date",
                         tables={t: {"path": str(folder / e.path), "rows": e.rows} for t, e in m.tables.items()},
                         recording=str(folder / m.recording) if m.recording else "")
            reports = sorted(str(folder / f) for f in m.files if f.endswith(".md"))
            if reports:
                entry["report"] = reports[0]
            if problem:
                entry["state"] = "stale"
            elif name in expected:
                if m.key == expected[name].key:  # the latest is the version expected: checked above
                    ok, why = m, "up to date"
                else:
                    ok, why = complete_version(wh, expected[name], hashes)
                fresh = ok is not None and expected[name].version == m.version
                entry["state"] = "fresh" if fresh else "stale"
                entry["reason"] = "up to date" if fresh else why
            else:
                entry["state"] = "stale"
                entry["reason"] = plan_error or "no corpus known"
        stages.append(entry)
    return stages
