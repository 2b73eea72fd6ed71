"""The ingest item stage: one corpus file -> six tables keyed by the file's sha256."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from pipeline.stage import Item
from pipeline.schema import conform
from stages.ingest import STAGE, Params, run_item


@pytest.mark.corpus
def test_run_item_uses_item_sha_and_conforms(corpus_dir: Path):
    path = corpus_dir / "q2demo-test10.dm2"
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    tables = run_item(Item(path=path, sha256=sha, size=path.stat().st_size), Params())
    assert set(tables) == set(STAGE.outputs)
    for name, schema in STAGE.outputs.items():
        conform(tables[name], schema, name)  # what the framework enforces on write
    demo = tables["demos"].to_pylist()[0]
    assert (demo["demo_id"], demo["status"], demo["map"], demo["frames"]) == (sha, "ok", "q2dm1", 7)
    assert set(tables["frames"]["demo_id"].to_pylist()) == {sha}


def test_bad_file_is_a_row_not_an_exception(tmp_path: Path):
    p = tmp_path / "junk.dm2.gz"
    p.write_bytes(b"\x1f\x8b" + b"junk" * 10)
    t = run_item(Item(path=p, sha256="x" * 64, size=p.stat().st_size), Params(max_inflated_mb=1))
    assert t["demos"]["status"][0].as_py() == "error"
    assert t["errors"].num_rows >= 1 and t["errors"]["path"][0].as_py() == str(p)


def test_the_corpus_patterns_find_every_demo_format_and_nothing_else(tmp_path: Path):
    from pipeline.items import discover

    names = ["a.dm2", "B.DM2", "c.dm2.gz", "sub/d.mvd2", "e.mvd2.gz", "notes.txt", "f.dm2.bak",
             "g.gz", "h.mvd"]
    for n in names:
        (tmp_path / n).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / n).write_bytes(b"x")
    found = [p.relative_to(tmp_path).as_posix() for p in discover(tmp_path, STAGE.corpus_patterns)]
    assert found == ["B.DM2", "a.dm2", "c.dm2.gz", "e.mvd2.gz", "sub/d.mvd2"]
