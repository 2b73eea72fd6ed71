"""read_demo: format detection, gzip, the decoder contract, a decoder fault kept apart."""

from __future__ import annotations

import gzip
import hashlib
from pathlib import Path

import pyarrow as pa
import pytest

from schemas.ingest import TABLES
from stages.demo.reader import decode_bytes, inflate, read_demo


@pytest.mark.corpus
def test_gzip_reads_like_plain(corpus_dir: Path, tmp_path: Path):
    src = corpus_dir / "q2demo-test10.dm2"
    gz = tmp_path / "q2demo-test10.dm2.gz"
    gz.write_bytes(gzip.compress(src.read_bytes()))
    plain, packed = read_demo(src), read_demo(gz)
    assert packed["demos"]["compressed"][0].as_py() is True
    assert plain["demos"]["compressed"][0].as_py() is False
    assert packed["demos"]["demo_id"][0].as_py() == hashlib.sha256(gz.read_bytes()).hexdigest()
    for name in ("frames", "entities", "events", "configstrings"):
        assert packed[name].drop(["demo_id"]).equals(plain[name].drop(["demo_id"])), name


@pytest.mark.corpus
def test_tables_conform_to_schemas(corpus_dir: Path):
    t = read_demo(corpus_dir / "libq2-test.dm2", demo_id="abc")
    assert set(t) == set(TABLES)
    for name, schema in TABLES.items():
        assert t[name].schema.equals(schema), name
        if t[name].num_rows:
            assert set(t[name]["demo_id"].to_pylist()) == {"abc"}


def test_inflate_cap_and_ok():
    data = b"0123456789" * 1000
    assert inflate(gzip.compress(data), 1 << 20) == (data, None, 0)
    out, err, off = inflate(gzip.compress(data), 100)
    assert len(out) == 100 and off == 100 and "cap" in err


def test_mvd2_magic_dispatches_to_mvd2_reader():
    """A file starting with MVD2 is never fed to the .dm2 decoder."""
    t = decode_bytes(b"MVD2" + b"\0" * 8)
    assert t["demos"]["format"][0].as_py() == "mvd2"
    assert t["demos"]["status"][0].as_py() == "error"


@pytest.mark.corpus
def test_a_decoder_bug_is_an_error_row_not_an_exception(corpus_dir: Path, monkeypatch):
    """A fault in our own decoder (not in the file) must not stop a corpus run: the
    demo gets status ``error`` and one row naming the bug, at offset -1 (no byte of
    the file is to blame), and the file is still identified by its content."""
    from stages.demo import reader

    def broken(buf: bytes, *, path: str = ""):
        raise IndexError("index 7 is out of bounds")

    monkeypatch.setattr(reader, "decode_dm2", broken)
    src = corpus_dir / "libq2-test.dm2"
    t = read_demo(src)
    assert t["demos"]["status"][0].as_py() == "error"
    assert t["demos"]["demo_id"][0].as_py() == hashlib.sha256(src.read_bytes()).hexdigest()
    assert t["errors"].select(["offset", "message"]).to_pylist() == [
        {"offset": -1, "message": "internal decoder error: IndexError: index 7 is out of bounds"}]
    assert t["frames"].num_rows == 0


@pytest.mark.corpus
@pytest.mark.parametrize("name", ["q2demo-test.mvd2", "libq2-testduel.dm2"])
def test_decoding_leaves_no_reference_cycles(corpus_dir: Path, name: str):
    """A decoder in a reference cycle keeps its state arrays (tens of MB for a demo)
    alive until the garbage collector runs: ingest memory then grows with the corpus.
    (The MVD decoder's table of bound methods was such a cycle.) Both the fast path
    and, on a cut file, the reference path must leave nothing for the collector."""
    import gc

    raw = (corpus_dir / name).read_bytes()
    decode_bytes(raw[:1000])  # first use: imports and compiled-code caches settle
    gc.collect()
    was = gc.isenabled()
    gc.disable()
    try:
        for data in (raw, raw[:len(raw) // 2]):
            decode_bytes(data)
            assert gc.collect() == 0
    finally:
        if was:
            gc.enable()


@pytest.mark.corpus
@pytest.mark.parametrize("name", ["libq2-testduel.dm2", "q2demo-test.mvd2"])
def test_dictionary_tables_hold_the_same_values(corpus_dir: Path, name: str):
    """``dictionary=True`` (what the ingest stage asks for) keeps the ids and model names
    dictionary-encoded; cast to the schema they are the default tables exactly, and the
    dictionaries are small: one demo id, the models set in the configstrings."""
    plain, held = read_demo(corpus_dir / name), read_demo(corpus_dir / name, dictionary=True)
    for table, schema in TABLES.items():
        assert held[table].cast(schema).equals(plain[table]), table
    assert len(held["entities"]["demo_id"].combine_chunks().dictionary) == 1
    models = held["entities"]["model"].combine_chunks()
    assert pa.types.is_dictionary(models.type) and len(models.dictionary) < 256
    assert pa.types.is_dictionary(held["frames"]["weapon"].type)
