"""Parquet options for one duel's ``frames`` table: the write, the read-back, the values.

Issue 35's note: on the synthetic duels, parquet encoding costs about 0.9 of decoding, two
thirds of it ``frames.stats`` (``fixed_size_list<int16>[32]``, a contract column whose
type readers must keep getting). This times writing one duel's frames (24,000 rows) to
memory as ``parts.parquet_bytes`` does, with today's options and with each candidate, and
reading the bytes back with pyarrow and polars; each candidate must read back exactly
today's types and values. CPU time (``time.process_time``, all threads) over ``--repeats``
writes per round; the candidates take turns within each round (order rotated), and the
figures are the medians over ``--rounds`` rounds of each candidate's time over today's in
the same round, so machine load cancels out.

The frames table is the item file of the ingest stage (``_items/ingest/**/frames.parquet``,
the part it links as is) of the first duel of a warehouse that ran ingest on
``pipeline synth --demos 12 --frames 12000`` demos, or (``--demo``) one demo's, decoded.

    python -m bench.bench_frames_write --warehouse WH [--rounds 5] [--repeats 20] [--json OUT]
    python -m bench.bench_frames_write --demo ../shared/corpus/libq2-testduel.dm2
"""

from __future__ import annotations

import argparse
import base64
import io
import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline import parts
from schemas.ingest import FRAMES

Writer = Callable[[pa.Table], pa.Buffer]
#: the leaf column of ``stats`` in the file: per-column ``compression``, ``column_encoding``
#: and ``use_dictionary`` must name it (given the top-level name "stats", pyarrow 26
#: silently ignores the setting; a column a ``compression`` dict leaves out is uncompressed)
STATS_LEAF = "stats.list.element"


def duel_frames(warehouse: Path) -> pa.Table:
    """The frames of the warehouse's first duel (by item key), as the stage handed them."""
    found = sorted((warehouse / "_items" / "ingest").glob("*/*/frames.parquet"))
    if not found:
        raise SystemExit(f"error: no ingest item frames.parquet under {warehouse}/_items/ingest")
    return pq.read_table(found[0])


def demo_frames(path: Path) -> pa.Table:
    """The frames of one demo file, decoded in memory as the stage hands them over."""
    from stages.demo.reader import read_demo  # (the compiled decoder: only when asked)
    return parts.conform_held(read_demo(path, demo_id="d")["frames"], FRAMES, "frames")


def _write(table: pa.Table, physical: pa.Schema, **overrides: Any) -> pa.Buffer:
    """``table`` (of ``physical``) as one parquet file declaring FRAMES, as ``open_writer``
    writes it, with ``overrides`` on today's options."""
    sink = pa.BufferOutputStream()
    opts = {**parts.write_options(FRAMES), **overrides}
    w = pq.ParquetWriter(sink, physical, store_schema=False, **opts)
    w.add_key_value_metadata({"ARROW:schema": base64.b64encode(FRAMES.serialize().to_pybytes())})
    w.write_table(table, row_group_size=parts.ROW_GROUP_ROWS)
    w.close()
    return sink.getvalue()


def _not_null_elements(schema: pa.Schema) -> pa.Schema:
    """``schema`` with each fixed-size list's element declared non-nullable."""
    out = []
    for f in schema:
        if pa.types.is_fixed_size_list(f.type):
            elem = f.type.value_field.with_nullable(False)
            f = f.with_type(pa.list_(elem, f.type.list_size))
        out.append(f)
    return pa.schema(out, metadata=schema.metadata)


def candidates(written: pa.Table) -> dict[str, Writer]:
    """name -> a write of ``written`` (the ``as_written`` table). Today's first."""
    phys = written.schema
    leaves = [f.name for f in phys]
    lz4_but_stats = {**{n: "lz4" for n in leaves if n != "stats"}, STATS_LEAF: "none"}
    text = parts.write_options(FRAMES)["use_dictionary"]
    nn = _not_null_elements(phys)
    return {
        "today": lambda t: _write(t, phys),
        "today, again (control)": lambda t: _write(t, phys),
        "stats uncompressed": lambda t: _write(t, phys, compression=lz4_but_stats),
        "all uncompressed": lambda t: _write(t, phys, compression="none"),
        "data pages v2": lambda t: _write(t, phys, data_page_version="2.0"),
        "non-null elements": lambda t: _write(t.cast(nn), nn),
        "page index off (default)": lambda t: _write(t, phys, write_page_index=False),
        "data_page_size 8 MB": lambda t: _write(t, phys, data_page_size=8 << 20),
        "stats PLAIN": lambda t: _write(t, phys, column_encoding={STATS_LEAF: "PLAIN"}),
        "stats uncompressed + non-null": lambda t: _write(t.cast(nn), nn, compression=lz4_but_stats),
        "stats uncompressed + v2": lambda t: _write(t, phys, compression=lz4_but_stats,
                                                   data_page_version="2.0"),
        # beyond the brief's list
        "stats dictionary": lambda t: _write(t, phys, use_dictionary=[*text, STATS_LEAF]),
        "write_batch_size 1M": lambda t: _write(t, phys, write_batch_size=1 << 20),
        "write_batch_size 8k": lambda t: _write(t, phys, write_batch_size=8192),
        "stats DELTA_BINARY_PACKED": lambda t: _write(
            t, phys, column_encoding={STATS_LEAF: "DELTA_BINARY_PACKED"}),
    }


def shares(written: pa.Table, repeats: int) -> dict[str, float]:
    """CPU ms of today's write of the table without ``stats``, and of ``stats`` alone
    (what the column costs, for reference)."""
    rest = written.drop_columns(["stats"])
    alone = written.select(["stats"])
    def one(t: pa.Table) -> pa.Buffer:
        sink = pa.BufferOutputStream()
        opts = parts.write_options(FRAMES)
        opts["use_dictionary"] = [c for c in opts["use_dictionary"] if c in t.column_names]
        opts["write_statistics"] = [c for c in opts["write_statistics"] or [] if c in t.column_names] or False
        with pq.ParquetWriter(sink, t.schema, **opts) as w:
            w.write_table(t, row_group_size=parts.ROW_GROUP_ROWS)
        return sink.getvalue()
    return {"without_stats_ms": round(1e3 * _cpu(lambda: one(rest), repeats), 3),
            "stats_alone_ms": round(1e3 * _cpu(lambda: one(alone), repeats), 3)}


def _cpu(fn: Callable[[], Any], repeats: int) -> float:
    """CPU seconds per call of ``fn``, over ``repeats`` calls."""
    t0 = time.process_time()
    for _ in range(repeats):
        fn()
    return (time.process_time() - t0) / repeats


def _check(buf: pa.Buffer, want_pa: pa.Table, want_pl: pl.DataFrame) -> dict[str, bool]:
    """Whether the bytes read back today's types and values, by pyarrow and by polars."""
    got = pq.read_table(pa.BufferReader(buf))
    got_pl = pl.read_parquet(io.BytesIO(buf.to_pybytes()))
    return {"pyarrow_type": got.schema.equals(want_pa.schema, check_metadata=True),
            "pyarrow_values": got.equals(want_pa),
            "polars_type": got_pl.schema == want_pl.schema,
            "polars_values": got_pl.equals(want_pl, null_equal=True)}


def run(table: pa.Table, rounds: int, repeats: int) -> dict[str, Any]:
    written = parts._one_chunk(parts.as_written(table, FRAMES))
    writers = candidates(written)
    today = writers["today"](written)
    if not today.equals(parts.parquet_bytes(table, FRAMES)):
        raise SystemExit("error: the bench's writer no longer writes what parts.parquet_bytes does")
    want_pa = pq.read_table(pa.BufferReader(today))
    want_pl = pl.read_parquet(io.BytesIO(today.to_pybytes()))
    names = list(writers)
    bufs = {n: w(written) for n, w in writers.items()}
    for n in names:  # warm up every path once before any timing
        _cpu(lambda: writers[n](written), 3)
    out: dict[str, dict[str, Any]] = {
        n: {"bytes": bufs[n].size, "same_bytes_as_today": bufs[n].equals(today),
            **_check(bufs[n], want_pa, want_pl)} for n in names}
    times: dict[str, dict[str, list[float]]] = {n: {"write": [], "read_pa": [], "read_pl": []}
                                                for n in names}
    for r in range(rounds):
        order = names[r % len(names):] + names[:r % len(names)]
        for n in order:
            buf, raw = bufs[n], bufs[n].to_pybytes()
            times[n]["write"].append(_cpu(lambda: writers[n](written), repeats))
            times[n]["read_pa"].append(_cpu(lambda: pq.read_table(pa.BufferReader(buf)), repeats))
            times[n]["read_pl"].append(_cpu(lambda: pl.read_parquet(io.BytesIO(raw)), repeats))
    for n in names:
        for k, series in times[n].items():
            out[n][f"{k}_ms"] = round(1e3 * statistics.median(series), 3)
            out[n][f"{k}_vs_today"] = round(statistics.median(
                s / t for s, t in zip(series, times["today"][k])), 3)
    return {"rows": table.num_rows, "rounds": rounds, "repeats": repeats,
            "today_by_part": shares(written, repeats), "candidates": out}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--warehouse", type=Path, help="a warehouse that ran ingest on duels")
    src.add_argument("--demo", type=Path, help="or one demo file (e.g. ../shared/corpus/libq2-testduel.dm2)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=20, help="writes (and reads) per timing")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    a = ap.parse_args(argv)
    res = run(duel_frames(a.warehouse) if a.warehouse else demo_frames(a.demo), a.rounds, a.repeats)
    text = json.dumps(res, indent=1)
    if a.json:
        a.json.write_text(text)
    print("today's write by part (CPU ms):", res["today_by_part"])
    cols = ["bytes", "write_ms", "write_vs_today", "read_pa_vs_today", "read_pl_vs_today"]
    print(f"{'candidate':32s} " + " ".join(f"{c:>16s}" for c in cols) + "  read-back equal")
    for n, c in res["candidates"].items():
        ok = all(c[k] for k in ("pyarrow_type", "pyarrow_values", "polars_type", "polars_values"))
        bad = "" if ok else " (" + ", ".join(k for k in ("pyarrow_type", "pyarrow_values",
                                                          "polars_type", "polars_values")
                                             if not c[k]) + " differ)"
        print(f"{n:32s} " + " ".join(f"{c[k]:>16}" for k in cols) + f"  {ok}{bad}")


if __name__ == "__main__":
    sys.exit(main())
