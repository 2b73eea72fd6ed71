"""What a stage declares beyond upstream tables: named inputs, files, params it reads, and
the stages its view reads. Toy stages only: the framework knows nothing of Quake."""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import pyarrow as pa
import pytest

from pipeline.errors import PipelineError
from pipeline.executor import ExecutorSpec
from pipeline.layout import Warehouse
from pipeline.runner import RunOptions, Runner
from pipeline.stage import Stage

from .toy import STAGES, write_corpus

EXTRAS = pa.schema([pa.field("name", pa.string()), pa.field("size", pa.int64()),
                    pa.field("factor", pa.float64()), pa.field("has_total", pa.bool_())])


@dataclass(frozen=True)
class ExtrasParams:
    pass


def extras(ctx, params: ExtrasParams) -> dict[str, pa.Table]:
    """Lists its named input files; reads the scale stage's params and asks for a table."""
    files = ctx.inputs("extras")
    factor = ctx.params("scale").factor
    return {"extras": pa.table({"name": [Path(f.path).name for f in files],
                                "size": [f.size for f in files], "factor": [factor] * len(files),
                                "has_total": [ctx.has("sum", "total")] * len(files)},
                               schema=EXTRAS)}


def load_view(ctx, rec, params) -> None:
    """The first stage's view draws a figure of a later stage when the run holds it."""
    text = f"total {ctx.table('sum', 'total')['total'][0].as_py()}" if ctx.has("sum", "total") \
        else "no total"
    rec.document("/note", text)


def bad_write(ctx, params) -> dict[str, pa.Table]:
    ctx.write_file("undeclared.txt", "x")
    return {"extras": EXTRAS.empty_table()}


def stages(extra_run=extras):
    load, scale, total = STAGES
    return (replace(load, log=load_view, view_reads=("sum",)), scale, total,
            Stage(name="extras", version="1", params=ExtrasParams, outputs={"extras": EXTRAS},
                  upstream=("scale",), run=extra_run, inputs={"extras": ("*.dat",)}))


def make(tmp_path: Path, sets=(), extra_dirs=(), run=extras) -> Runner:
    corpus = tmp_path / "corpus"
    if not corpus.exists():
        write_corpus(corpus)
    opts = RunOptions(warehouse=tmp_path / "wh", corpus=corpus, quiet=True, sets=tuple(sets),
                      executor=ExecutorSpec("process", 1), inputs={"extras": list(extra_dirs)})
    return Runner(stages(run), opts, echo=lambda s: None)


def states(results):
    return {r.name: r.state for r in results}


def manifest(tmp_path: Path, stage: str) -> dict:
    wh = Warehouse(tmp_path / "wh")
    return json.loads((wh.version_dir(stage, wh.latest_version(stage)) / "manifest.json").read_text())


def note(tmp_path: Path) -> str:
    wh = Warehouse(tmp_path / "wh")
    from rerun.chunk import RrdReader

    rrd = wh.version_dir("load", wh.latest_version("load")) / "load.rrd"
    for chunk in RrdReader(str(rrd)).stream():
        if chunk.entity_path == "/note":
            batch = chunk.to_record_batch()
            col = next(c for n, c in zip(batch.schema.names, batch.columns) if n.endswith(":text"))
            return col.flatten().to_pylist()[0]
    raise AssertionError("no /note in the recording")


def test_named_inputs_enter_the_key_and_reach_the_stage(tmp_path):
    d = tmp_path / "extra"
    d.mkdir()
    (d / "a.dat").write_bytes(b"12345")
    (d / "skip.txt").write_bytes(b"not matched")
    first = make(tmp_path, extra_dirs=[d]).run([])
    assert states(first)["extras"] == "ran"
    m = manifest(tmp_path, "extras")
    assert [i["path"] for i in m["inputs"]] == [str(d / "a.dat")] and m["inputs"][0]["input"] == "extras"
    # a new file reruns the stage that declares the input, and nothing else
    (d / "sub").mkdir()
    (d / "sub" / "B.DAT").write_bytes(b"xy")
    second = make(tmp_path, extra_dirs=[d]).run([])
    assert states(second) == {"load": "cached", "scale": "cached", "sum": "cached", "extras": "ran"}
    from pipeline.context import read_table

    wh = Warehouse(tmp_path / "wh")
    t = read_table(wh.version_dir("extras", wh.latest_version("extras")), "extras").to_pydict()
    assert t["name"] == ["a.dat", "B.DAT"] and t["size"] == [5, 2]  # path order: a.dat < sub/B.DAT
    # the stage read scale's effective params; a table outside its upstream is not "had"
    assert t["factor"] == [2.0, 2.0] and t["has_total"] == [False, False]


def test_no_input_folder_gives_an_empty_input_and_a_missing_one_an_error(tmp_path):
    assert states(make(tmp_path).run([]))["extras"] == "ran"
    assert manifest(tmp_path, "extras")["tables"]["extras"]["rows"] == 0
    with pytest.raises(PipelineError, match="does not exist"):
        make(tmp_path, extra_dirs=[tmp_path / "nope"]).run([])


def test_a_view_reads_a_later_stage_and_is_redrawn_when_it_changes(tmp_path):
    make(tmp_path).run([])
    m = manifest(tmp_path, "load")
    assert m["recording"] == "load.rrd" and m["recording_inputs"] == {"sum": manifest(tmp_path, "sum")["version"]}
    assert note(tmp_path) == "total 680.0"  # 2 x (sum of the toy corpus, 340)
    again = make(tmp_path, sets=["scale.factor=3"]).run([])
    assert states(again)["load"] == "cached"      # the tables are not recomputed ...
    assert note(tmp_path) == "total 1020.0"        # ... but the view is redrawn
    assert manifest(tmp_path, "load")["recording_inputs"]["sum"] == manifest(tmp_path, "sum")["version"]
    # a run without the later stage draws without it, and a full run redraws with it
    make(tmp_path).run(["load"])
    assert note(tmp_path) == "no total"
    make(tmp_path).run([])
    assert note(tmp_path) == "total 680.0"  # 2 x (sum of the toy corpus, 340)


def test_the_recording_is_checksummed_like_the_tables(tmp_path):
    make(tmp_path).run([])
    wh = Warehouse(tmp_path / "wh")
    folder = wh.version_dir("load", wh.latest_version("load"))
    (folder / "load.rrd").write_bytes(b"garbage")
    assert states(make(tmp_path).run([]))["load"] == "ran"


def test_undeclared_files_are_refused(tmp_path):
    with pytest.raises(ValueError, match="not among the files"):
        make(tmp_path, run=bad_write).run([])
