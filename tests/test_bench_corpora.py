"""The corpora ``bench_ingest_stage`` times are real demos that decode cleanly: a figure
measured on files that fail early would say nothing of the stage."""

from __future__ import annotations

import hashlib

import pytest

from bench.bench_ingest_stage import TINY, block_ends, tiny_copies
from stages.demo.reader import read_demo

pytestmark = pytest.mark.corpus


def test_tiny_copies_decode_to_the_tiny_demos_tables(corpus_dir, tmp_path):
    """Each copy carries one more block of k svc_nop bytes: the same tables as the tiny
    demo (its frames, entities, events, configstrings), status ok, and a content hash
    of its own, so the stage parses every one of them."""
    paths = tiny_copies(tmp_path, 5, corpus_dir)
    src = (corpus_dir / TINY).read_bytes()
    ends, _ = block_ends(src)
    assert [len(p.read_bytes()) - len(src) for p in paths] == [4 + k for k in range(1, 6)]
    assert len({hashlib.sha256(p.read_bytes()).hexdigest() for p in paths}) == 5
    want = read_demo(corpus_dir / TINY, demo_id="d")
    assert want["demos"]["status"][0].as_py() == "ok"
    for p in paths:
        got = read_demo(p, demo_id="d")
        assert got["demos"]["status"][0].as_py() == "ok"
        assert got["errors"].num_rows == 0
        for name in ("frames", "entities", "events", "configstrings"):
            assert got[name].equals(want[name]), (p.name, name)
        # the copy's blocks are the tiny demo's and the nop block (the end marker after)
        assert block_ends(p.read_bytes())[0][:-1] == ends
