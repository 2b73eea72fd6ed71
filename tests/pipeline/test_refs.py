"""Table handles for fanned-out jobs: the rows a job asks for, read where it runs."""

from __future__ import annotations

import pickle

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipeline import parts
from pipeline.refs import MemoryRef, TableRef

SCHEMA = pa.schema([pa.field("demo_id", pa.string(), nullable=False), pa.field("map", pa.string()),
                    pa.field("frame", pa.int32())])


def _table() -> pa.Table:
    return pa.table({"demo_id": ["a", "a", "b", "c", "c", "c"],
                     "map": ["q2dm1", "q2dm1", "q2dm2", "q2dm1", None, "q2dm2"],
                     "frame": pa.array([0, 1, 0, 0, 1, 2], pa.int32())}, schema=SCHEMA)


@pytest.fixture(params=["file", "parts", "memory"])
def ref(request, tmp_path):
    t = _table()
    if request.param == "memory":
        return MemoryRef(t)
    if request.param == "file":
        pq.write_table(t, tmp_path / "t.parquet")
        return TableRef(str(tmp_path / "t.parquet"), SCHEMA)
    (tmp_path / "t").mkdir()  # an item stage's folder of parts, as PartWriter writes them
    for k in range(2):
        (tmp_path / "t" / f"part-{k:05d}.parquet").write_bytes(
            parts.parquet_bytes(t.slice(3 * k, 3), SCHEMA))
    return TableRef(str(tmp_path / "t"), SCHEMA)


def test_a_ref_reads_the_rows_and_columns_asked_for_after_a_pickle_round_trip(ref):
    ref = pickle.loads(pickle.dumps(ref))
    on_map = ref.read(["demo_id", "frame"], where={"map": "q2dm1"})
    assert on_map.column_names == ["demo_id", "frame"]
    assert sorted(zip(on_map["demo_id"].to_pylist(), on_map["frame"].to_pylist())) == \
        [("a", 0), ("a", 1), ("c", 0)]  # the null map matches nothing
    both = ref.read(where={"demo_id": ["c", "b"], "map": "q2dm2"})
    assert sorted(both["demo_id"].to_pylist()) == ["b", "c"]
    assert ref.read().num_rows == 6
    assert ref.read(where={"demo_id": []}).num_rows == 0


def test_the_context_refuses_a_ref_to_an_undeclared_or_missing_table(tmp_path):
    from dataclasses import dataclass

    from pipeline.context import WarehouseContext
    from pipeline.executor import ExecutorSpec
    from pipeline.stage import Stage

    @dataclass(frozen=True)
    class P:
        pass

    up = Stage(name="up", version="1", params=P, outputs={"t": SCHEMA}, run=lambda ctx, p: {})
    me = Stage(name="me", version="1", params=P, outputs={}, run=lambda ctx, p: {}, upstream=("up",))
    (tmp_path / "up").mkdir()
    ctx = WarehouseContext({"up": up, "me": me}, {"up": tmp_path / "up"}, "me", tmp_path / "me",
                           ExecutorSpec())
    with pytest.raises(KeyError, match="declares no table 'x'"):
        ctx.ref("up", "x")
    with pytest.raises(FileNotFoundError):
        ctx.ref("up", "t")
    pq.write_table(_table(), tmp_path / "up" / "t.parquet")
    assert ctx.ref("up", "t").read(where={"map": "q2dm2"}).num_rows == 2
