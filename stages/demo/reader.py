"""Entry point: one demo file (any supported format) -> the six ingest tables.

``read_demo`` never raises and never hangs on bad input: every fault becomes
an ``errors`` row (path, byte offset, message), the frames decoded before it
are kept and ``demos.status`` says ``ok``, ``partial`` or ``error``.

Decoder contract (shared by the .dm2 and .mvd2 readers)::

    decode_dm2(buf: bytes, *, path: str = "") -> DemoColumns      # stages/demo/dm2/
    decode_mvd2(buf: bytes, *, path: str = "") -> DemoColumns     # stages/demo/mvd2/

``buf`` is the whole inflated file. A decoder fills a
:class:`~stages.demo.columns.DemoColumns`: ``meta`` (``format``, ``protocol``,
``game_dir``, ``playernum``), configstrings, frames, entities, events, and
``add_error(offset, message)`` for the first fault it stops at (it catches
its own ``DemoError`` and keeps what it decoded). Offsets are absolute
positions in ``buf``. The reader adds ``demo_id``, path, size, compression
and status, and turns the columns into tables with ``DemoColumns.to_tables``.
"""

from __future__ import annotations

import hashlib
import importlib
import zlib
from pathlib import Path

import pyarrow as pa

from schemas.ingest import TABLES

from .columns import DemoColumns
from .dm2 import decode_dm2
from .protocol import GZIP_MAGIC, MVD_MAGIC

DEFAULT_MAX_INFLATED_BYTES = 512 * 1024 * 1024
_CHUNK = 1 << 20


def inflate(raw: bytes, max_inflated_bytes: int) -> tuple[bytes, str | None, int]:
    """Gunzip ``raw`` up to a size cap; return ``(data, error, error_offset)``.

    The cap is enforced while inflating (a gzip bomb never allocates more
    than ``max_inflated_bytes`` + one chunk). On a fault the data inflated so
    far is returned with the error; the offset is in the inflated stream.
    """
    d = zlib.decompressobj(wbits=31)
    out = bytearray()
    data = raw
    try:
        while data:
            out += d.decompress(data, _CHUNK)
            if len(out) > max_inflated_bytes:
                return (bytes(out[:max_inflated_bytes]),
                        f"inflated size exceeds the cap of {max_inflated_bytes} bytes",
                        max_inflated_bytes)
            data = d.unconsumed_tail
            if d.eof:
                break
        if not d.eof:
            return bytes(out), "truncated gzip stream", len(out)
    except zlib.error as exc:
        return bytes(out), f"corrupt gzip stream: {exc}", len(out)
    return bytes(out), None, 0


def _decoder(buf: bytes):
    """(format, decode function or None, why-not) chosen by magic bytes."""
    if buf[:4] == MVD_MAGIC:
        try:
            mod = importlib.import_module("stages.demo.mvd2")
        except ImportError:
            return "mvd2", None, "no .mvd2 reader is installed"
        decode = getattr(mod, "decode_mvd2", None)
        return "mvd2", decode, None if decode else "the .mvd2 reader has no decode_mvd2"
    return "dm2", decode_dm2, None


def read_demo(path: str | Path, *, max_inflated_bytes: int = DEFAULT_MAX_INFLATED_BYTES,
              demo_id: str | None = None, dictionary: bool = False) -> dict[str, pa.Table]:
    """Decode one demo file into the ``schemas.ingest`` tables.

    Parameters
    ----------
    path : file to read (``.dm2``, ``.mvd2``, optionally gzip-compressed;
        the format is told by magic bytes, not by the name).
    max_inflated_bytes : cap on the inflated size of a compressed file.
    demo_id : sha256 of the file bytes when the caller already knows it.
    dictionary : leave the text columns that repeat a few values in every row
        (``demo_id``, ``model``, ``weapon``, the events' ``kind``, ``text``, ``means``
        and ``item``) dictionary-encoded: the same values, without a string per row
        (what the ingest stage writes; readers of its files get plain strings). False:
        every column exactly as the schema says.

    Returns
    -------
    dict of ``demos``, ``frames``, ``entities``, ``events``,
    ``configstrings``, ``errors`` tables.
    """
    path_s = str(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        cols = DemoColumns()
        cols.add_error(0, f"cannot read file: {exc.strerror or exc}")
        return _as_asked(cols.to_tables(demo_id or "", path_s, status="error",
                                         error=cols.errors[0][1]), dictionary)
    return decode_bytes(raw, path=path_s, max_inflated_bytes=max_inflated_bytes,
                        demo_id=demo_id, dictionary=dictionary)


def decode_bytes(raw: bytes, *, path: str = "", max_inflated_bytes: int = DEFAULT_MAX_INFLATED_BYTES,
                 demo_id: str | None = None, dictionary: bool = False) -> dict[str, pa.Table]:
    """``read_demo`` on bytes already in memory (tests, fuzzing)."""
    demo_id = demo_id or hashlib.sha256(raw).hexdigest()
    compressed = raw[:2] == GZIP_MAGIC
    buf, gz_error, gz_offset = (inflate(raw, max_inflated_bytes) if compressed
                                else (raw, None, 0))
    fmt, decode, why_not = _decoder(buf)
    cols = DemoColumns()
    if not raw:
        cols.add_error(0, "empty file")
    elif decode is None:
        cols.add_error(0, why_not or "unsupported format")
    else:
        try:
            cols = decode(buf, path=path)
        except Exception as exc:  # a decoder bug must not stop a corpus run
            cols.add_error(-1, f"internal decoder error: {type(exc).__name__}: {exc}")
    if gz_error:
        cols.add_error(gz_offset, gz_error)
    cols.meta.setdefault("format", fmt)
    status = "ok"
    if cols.errors:
        status = "partial" if cols.n_frames else "error"
    elif not cols.n_frames:
        cols.add_error(len(buf), "no frames in file")
        status = "error"
    error = "; ".join(m for _, m in cols.errors) or None
    return _as_asked(cols.to_tables(demo_id, path, format=cols.meta["format"], compressed=compressed,
                                    size_bytes=len(raw), status=status, error=error), dictionary)


def _as_asked(tables: dict[str, pa.Table], dictionary: bool) -> dict[str, pa.Table]:
    """Dictionary-encoded text columns made plain unless ``dictionary``."""
    return tables if dictionary else plain(tables)


def plain(tables: dict[str, pa.Table]) -> dict[str, pa.Table]:
    """Each table exactly as ``schemas.ingest`` declares it: text held as a dictionary made
    plain (the same values; two decoders may hold them in different dictionaries)."""
    return {name: t.cast(TABLES[name]) if t.schema != TABLES[name] else t
            for name, t in tables.items()}
