"""Fuzzing the reader: any bytes give tables and a status, never an exception or a hang."""

from __future__ import annotations

import gzip
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.schema import conform
from schemas.ingest import TABLES
from stages.demo import dm2
from stages.demo.reader import decode_bytes, plain

CORPUS = Path(__file__).resolve().parents[3] / ".." / "shared" / "corpus"
SMALL = CORPUS / "libq2-test.dm2"
BASE = SMALL.read_bytes() if SMALL.exists() else b""

# Inputs that once broke the reader, kept as regression cases: (name, bytes builder).
REGRESSIONS: dict[str, bytes] = {
    "four_bytes_of_minus_one": b"\xff\xff\xff\xff",
    "length_then_nothing": b"\x10\x00\x00\x00",
    "serverdata_cut_in_string": b"\x0a\x00\x00\x00\x0c\x22\x00\x00\x00\x00\x00\x00\x00\x01",
    "gzip_magic_only": b"\x1f\x8b",
    "mvd_magic_only": b"MVD2",
}


def _same_both_paths(data: bytes) -> None:
    """Where the compiled path accepts a file, it must agree with the reference path."""
    fast = dm2.decode_dm2_fast(data)
    if fast is None:
        return
    a, b = plain(fast.to_tables("id", "p")), plain(dm2.decode_dm2_python(data).to_tables("id", "p"))
    for name in a:
        assert a[name].equals(b[name]), name


def _check(data: bytes) -> None:
    if data[:2] != b"\x1f\x8b" and data[:4] != b"MVD2":
        _same_both_paths(data)
    t = decode_bytes(data, max_inflated_bytes=4 << 20)  # returns: a hang fails the run
    assert set(t) == set(TABLES)
    for name, schema in TABLES.items():
        assert t[name].schema.equals(schema), name
        conform(t[name], schema, name)  # no null where the schema allows none (the stage checks it)
    d = t["demos"].to_pylist()[0]
    assert d["status"] in ("ok", "partial", "error")
    assert (d["status"] == "ok") == (t["errors"].num_rows == 0)
    assert d["frames"] == len(t["frames"].column("frame").unique())
    for msg in t["errors"].column("message").to_pylist():
        assert "internal decoder error" not in msg  # a bug, not bad input
    for off in t["errors"].column("offset").to_pylist():
        assert -1 <= off <= max(len(data), 4 << 20)


@pytest.mark.parametrize("name", sorted(REGRESSIONS))
def test_regressions(name):
    _check(REGRESSIONS[name])


def _lights_head(edits: list[tuple[int, int]]) -> bytes:
    """The first 121 blocks of lights-base3.dm2 (ended by -1) with byte edits."""
    buf = bytearray((CORPUS / "lights-base3.dm2").read_bytes()[:20819] + b"\xff\xff\xff\xff")
    for pos, value in edits:
        buf[pos] = value
    return bytes(buf)


@pytest.mark.corpus
def test_regression_entities_out_of_order(corpus_dir):
    """Fuzz seed that once made the compiled path emit an entity twice: a flipped
    entity number breaks the ascending order; both paths now stop there."""
    data = _lights_head([(17176, 235)])
    _check(data)
    t = decode_bytes(data)
    assert t["demos"]["status"][0].as_py() == "partial"
    assert "entity 355 after entity 491: numbers out of order" in t["errors"]["message"][0].as_py()


@pytest.mark.corpus
def test_regression_configstring_after_negative_serverframe(corpus_dir):
    """Fuzz seed where a serverframe became negative: a configstring after it must
    still be dated by the next frame (once dated by the sign of the frame number)."""
    data = _lights_head([(20086, 128)])
    _check(data)
    assert decode_bytes(data)["demos"]["status"][0].as_py() == "ok"


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=2048))
def test_random_bytes(data):
    _check(data)


@pytest.mark.slow
@pytest.mark.corpus
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(0, max(len(BASE) - 1, 0)), st.integers(0, 255),
                          st.sampled_from(["set", "insert", "delete"])), min_size=1, max_size=8),
       st.integers(0, max(len(BASE), 0)))
def test_mutated_real_demo(edits, cut):
    if not BASE:
        pytest.skip("needs ../shared/corpus")
    buf = bytearray(BASE)
    for pos, value, op in edits:
        pos = min(pos, len(buf) - 1)
        if op == "set":
            buf[pos] = value
        elif op == "insert":
            buf.insert(pos, value)
        elif len(buf) > 1:
            del buf[pos]
    data = bytes(buf[:max(cut, 1)]) if cut < len(BASE) // 2 else bytes(buf)
    _check(data)


@pytest.mark.corpus
@settings(max_examples=30, deadline=None)
@given(st.integers(0, 4000), st.integers(0, 255))
def test_mutated_gzip_demo(pos, value):
    if not BASE:
        pytest.skip("needs ../shared/corpus")
    gz = bytearray(gzip.compress(BASE))
    gz[min(pos, len(gz) - 1)] = value
    _check(bytes(gz))


@pytest.mark.corpus
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(0, 12000), st.integers(0, 255)), min_size=1, max_size=4))
def test_mutated_frames_of_a_busy_demo(edits):
    """Byte edits past the first 8.8 kB (serverdata, most configstrings) of a
    demo with many entities and events: where the compiled path accepts the result,
    it must equal the reference path (this is how the two regressions above were found)."""
    if not (CORPUS / "lights-base3.dm2").exists():
        pytest.skip("needs ../shared/corpus")
    _check(_lights_head([(8800 + pos, value) for pos, value in edits]))
