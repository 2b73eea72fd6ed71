"""The events table of one demo: its rows merged in stream order, in a few whole-array steps.

A decoder hands over events in parts: rows the Python parsers add one at a time, and
blocks of whole columns from the compiled scans (``fastevents``), which interleave in
the stream. Every part is written into one float64 matrix of the numeric fields (NaN:
null; the ints fit exactly) and one matrix of text codes (-1: null); the rows are put
in stream order with one take of each matrix, and only then split into Arrow columns,
their validity bitmaps packed at once. Per demo that is a fixed few dozen numpy and
Arrow calls, where merging the parts' Arrow arrays cost several per column and part.
A text column comes out dictionary-encoded: its parts' dictionaries one after another
(a value may be there twice, or unused; casts and parquet read through that).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
import pyarrow as pa

from schemas import ingest as S

#: the numeric and the text fields of ``schemas.ingest.EVENTS``, in its order
NUMERIC = tuple(f.name for f in S.EVENTS if f.name != "demo_id" and not pa.types.is_string(f.type))
TEXT = tuple(f.name for f in S.EVENTS if f.name != "demo_id" and pa.types.is_string(f.type))
_TYPES = {f.name: f.type for f in S.EVENTS}
_NUMPY = {pa.int16(): np.int16, pa.int32(): np.int32, pa.float32(): np.float32}
_INT = np.array([pa.types.is_integer(_TYPES[n]) for n in NUMERIC])
_BITS = np.array([_TYPES[n].bit_width for n in NUMERIC])
_HI = np.where(_INT, 2.0 ** (_BITS - 1) - 1, np.inf)
_LO = np.where(_INT, -(2.0 ** (_BITS - 1)), -np.inf)


class Coded(NamedTuple):
    """A text column of a block: row i is ``dictionary[codes[i]]``, null where the code is
    -1 (the dictionary holds no nulls)."""

    codes: np.ndarray
    dictionary: pa.Array


class Nullable(NamedTuple):
    """A numeric column of a block: ``values``, null where ``null``."""

    values: np.ndarray
    null: np.ndarray


def events_columns(rows: Sequence[tuple[int, str, Mapping[str, Any]]], row_keys: Sequence[int],
                   blocks: Sequence[tuple[np.ndarray, Mapping[str, Any]]]) -> dict[str, pa.Array]:
    """The EVENTS columns but ``demo_id``: ``rows`` (frame, kind, {field: value}, at stream
    positions ``row_keys``) and ``blocks`` (stream positions, {field: ndarray | Nullable |
    Coded}; a field left out is null), rows in stream order (ties: rows first, then blocks
    in order)."""
    sizes = [len(rows)] + [len(k) for k, _ in blocks]
    n = sum(sizes)
    num = np.full((len(NUMERIC), n), np.nan)  # (a field's values contiguous)
    code = np.full((len(TEXT), n), -1, np.int32)
    # per text column: the dictionaries of its parts, one after another
    strings: list[dict[str, int]] = [{} for _ in TEXT]  # the rows' values, coded first
    if rows:
        _fill_rows(rows, num, code, strings)
    dictionaries = [[pa.array(list(s), pa.string())] if s else [] for s in strings]
    offsets = [len(s) for s in strings]
    at = len(rows)
    for (keys, block), size in zip(blocks, sizes[1:]):
        part = slice(at, at + size)
        for name, values in block.items():
            if isinstance(values, Coded):
                j = TEXT.index(name)
                code[j, part] = np.where(values.codes < 0, -1, values.codes + offsets[j])
                dictionaries[j].append(values.dictionary)
                offsets[j] += len(values.dictionary)
            elif isinstance(values, Nullable):
                num[NUMERIC.index(name), part] = np.where(values.null, np.nan, values.values)
            else:
                num[NUMERIC.index(name), part] = values
        at += size
    if blocks:
        order = np.argsort(np.concatenate([np.asarray(row_keys, np.int64)] + [k for k, _ in blocks]),
                           kind="stable")
        num, code = num.take(order, axis=1), code.take(order, axis=1)  # (C order, as made)
    null = np.isnan(num)
    num[null] = 0
    cols = dict(zip(NUMERIC, _columns(num, null, [_TYPES[name] for name in NUMERIC])))
    for name, indices, parts in zip(TEXT, _columns(code, code < 0, [pa.int32()] * len(TEXT)),
                                    dictionaries):
        dictionary = (parts[0] if len(parts) == 1 else pa.concat_arrays(parts) if parts
                      else _NO_STRINGS)
        cols[name] = pa.DictionaryArray.from_arrays(indices, dictionary, safe=False)
    return cols


_NO_STRINGS = pa.array([], pa.string())


def _columns(values: np.ndarray, null: np.ndarray, types: Sequence[pa.DataType]) -> list[pa.Array]:
    """Each row of ``values`` as an Arrow array of its type, null where ``null``: the
    validity bitmaps of all of them packed in one call."""
    valid = np.packbits(~null, axis=1, bitorder="little")
    nulls = np.count_nonzero(null, axis=1).tolist()
    out = []
    for j, type_ in enumerate(types):
        data = pa.py_buffer(np.ascontiguousarray(values[j], _NUMPY[type_]))
        out.append(pa.Array.from_buffers(type_, values.shape[1],
                                         [pa.py_buffer(valid[j]) if nulls[j] else None, data],
                                         null_count=nulls[j]))
    return out


def _fill_rows(rows: Sequence[tuple[int, str, Mapping[str, Any]]], num: np.ndarray,
               code: np.ndarray, strings: list[dict[str, int]]) -> None:
    """The Python rows into the first columns of ``num`` and ``code`` (each text field coded
    into its ``strings``), field by field; a value out of its column's range is an error,
    as Arrow's conversion of the row would make it."""
    n = len(rows)
    fields = [r[2] for r in rows]
    present = set().union(*fields)
    num[0, :n] = [r[0] for r in rows]
    kinds = strings[0]
    code[0, :n] = [kinds.setdefault(r[1], len(kinds)) for r in rows]
    for j, name in enumerate(TEXT[1:], 1):
        if name in present:
            seen = strings[j]
            code[j, :n] = [-1 if v is None else seen.setdefault(v, len(seen))
                           for v in (f.get(name) for f in fields)]
    for j, name in enumerate(NUMERIC[1:], 1):
        if name in present:
            values = np.array([f.get(name) for f in fields], np.float64)  # (None: NaN)
            if _INT[j] and ((values > _HI[j]) | (values < _LO[j])).any():
                raise OverflowError(f"event {name} value out of range for {_TYPES[name]}")
            num[j, :n] = values
