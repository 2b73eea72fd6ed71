"""Arrow and numpy helpers of the table builder (``columns.py``): whole columns, no rows.

Columns come from Arrow's memory pool (``pooled``: freed memory is reused by the next
demo), text that repeats a few values is dictionary-encoded (``repeated``,
``dictionary_column``), and tables are made against the schemas of
``schemas.ingest`` (``table``, with the dictionary types a column holds).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pyarrow as pa

from pipeline.parts import held_schema
from pipeline.schema import per_schema


def matrix(rows: list[tuple[int, ...]], width: int) -> np.ndarray:
    """Stack equal-length state tuples into an int64 matrix (one C-level conversion)."""
    if not rows:
        return np.zeros((0, width), dtype=np.int64)
    return np.array(rows, dtype=np.int64)


def repeated(value: str, n: int) -> pa.DictionaryArray:
    """``value`` n times, dictionary-encoded: n zero indices into ``[value]`` (a 64-character
    demo_id in every row of a table costs 4 bytes a row, not 64)."""
    return pa.DictionaryArray.from_arrays(pa.array(np.zeros(n, np.int32)), pa.array([value], pa.string()),
                                        safe=False)


def dictionary_column(index: np.ndarray, valid: np.ndarray, missing: int,
                      values: pa.Array) -> pa.DictionaryArray:
    """``values[index]`` as a dictionary column from buffers a kernel filled: int32
    ``index`` (0 where null) and ``valid``, its Arrow validity bitmap, with ``missing``
    zero bits (``tablekernels``' splits: no pass over the rows here). The indices come from
    our own kernels, always in range, so they are not checked again."""
    n = len(index)
    indices = pa.Array.from_buffers(pa.int32(), n, [pa.py_buffer(valid) if missing else None,
                                                    pa.py_buffer(index)], null_count=missing)
    return pa.DictionaryArray.from_arrays(indices, values, safe=False)


def concat_columns(chunks: list[tuple[np.ndarray, ...]], dtypes: tuple, width: int) -> tuple[np.ndarray, ...]:
    """Concatenate column chunks; empty -> zero-length columns of the right shape."""
    if not chunks:
        return tuple(np.zeros((0, width) if i == len(dtypes) - 1 else 0, dtype=d)
                     for i, d in enumerate(dtypes))
    if len(chunks) == 1:
        return chunks[0]
    return tuple(np.concatenate([c[i] for c in chunks]) for i in range(len(dtypes)))


def n_distinct(a: np.ndarray) -> int:
    """``len(np.unique(a))`` of an integer column, without its sort for the usual ones: a
    column in order (a .dm2's frames; a .mvd2's, one row per player) counts its steps,
    small non-negative values (client numbers) are counted in a table."""
    if len(a) < 2:
        return len(a)
    if (a[1:] >= a[:-1]).all():
        return 1 + int(np.count_nonzero(a[1:] != a[:-1]))
    if a.min() >= 0 and a.max() < 1 << 16:
        return int(np.count_nonzero(np.bincount(a)))
    return len(np.unique(a))


def pooled(shape, dtype) -> np.ndarray:
    """An uninitialised array in memory from Arrow's pool (reused across demos)."""
    dtype = np.dtype(dtype)
    n = math.prod(shape) if isinstance(shape, tuple) else shape
    return np.frombuffer(pa.allocate_buffer(n * dtype.itemsize), dtype).reshape(shape)


def table(cols: dict[str, Any], schema: pa.Schema) -> pa.Table:
    """The table of ``schema``'s columns; a text column given dictionary-encoded stays so
    (its field then has the dictionary type: ``reader`` makes it plain where asked)."""
    arrays = [c if isinstance(c, pa.Array) else pa.array(c, type_)
              for c, type_ in ((cols[name], type_) for name, type_ in fields(schema))]
    held = tuple((name, a.type) for (name, _), a in zip(fields(schema), arrays)
                 if isinstance(a, pa.DictionaryArray))
    return pa.Table.from_arrays(arrays, schema=held_schema(schema, held) if held else schema)


@per_schema
def fields(schema: pa.Schema) -> tuple[tuple[str, pa.DataType], ...]:
    """(name, type) of each field."""
    return tuple((f.name, f.type) for f in schema)
