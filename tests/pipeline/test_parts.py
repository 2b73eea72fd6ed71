"""Parquet parts: gathered small tables, linked big ones, dictionary-held text columns."""

from __future__ import annotations

import json
from pathlib import Path

import polars as pl
import pyarrow as pa
import pytest
import pyarrow.parquet as pq

from pipeline import items, parts
from pipeline.context import item_parts, read_table
from pipeline.executor import ExecutorSpec
from pipeline.keys import file_sha256
from pipeline.layout import ITEM_TABLES_FILE, Warehouse
from pipeline.runner import RunOptions, Runner

from .toy import STAGES, write_corpus

SCHEMA = pa.schema([pa.field("id", pa.string(), nullable=False, metadata={"doc": "whose row"}),
                    pa.field("i", pa.int64()), pa.field("name", pa.string())])


def _table(ident: str, start: int, n: int, dictionary: bool) -> pa.Table:
    ids = pa.array([ident] * n, pa.string())
    names = pa.array([f"n{k % 3}" for k in range(n)], pa.string())
    if dictionary:
        ids = pa.DictionaryArray.from_arrays(pa.array([0] * n, pa.int8()), pa.array([ident]))
        names = names.dictionary_encode()
    arrays = [ids, pa.array(range(start, start + n), pa.int64()), names]
    return parts.conform_held(pa.Table.from_arrays(arrays, names=SCHEMA.names), SCHEMA, "t")


def test_part_writer_ends_parts_by_size(tmp_path, monkeypatch):
    """Tables handed over without an item key end a part by its size only: each part one
    row group of at least ``ROW_GROUP_ROWS`` rows (the last one less), in order."""
    monkeypatch.setattr(parts, "ROW_GROUP_ROWS", 5)
    schema = pa.schema([pa.field("i", pa.int64())])
    w = parts.PartWriter(tmp_path / "t", schema)
    for k in range(7):
        w.add(pa.table({"i": list(range(k * 3, k * 3 + 3))}, schema=schema))
    w.add(schema.empty_table())
    w.close()
    files = sorted((tmp_path / "t").iterdir())
    assert [pq.read_metadata(p).num_rows for p in files] == [6, 6, 6, 3]
    assert all(pq.read_metadata(p).num_row_groups == 1 for p in files)
    assert read_table(tmp_path, "t", schema)["i"].to_pylist() == list(range(21))
    empty = parts.PartWriter(tmp_path / "e", schema)
    empty.close()
    assert read_table(tmp_path, "e", schema).num_rows == 0


def _key(cut: bool, k: int) -> str:
    """An item key (64 hex digits) that ends a part (0 modulo CUT_ONE_IN) or not."""
    return f"{0 if cut else 1:08x}{k:056x}"


def _write_items(folder: Path, items_: list[tuple[str, int]], reuse=None) -> parts.PartWriter:
    schema = pa.schema([pa.field("i", pa.int64())])
    w = parts.PartWriter(folder, schema, reuse)
    for key, start in items_:
        w.add(pa.table({"i": list(range(start, start + 3))}, schema=schema), key)
    w.close()
    return w


def _reusable(folder: Path, w: parts.PartWriter) -> dict[str, tuple[Path, str]]:
    """``w``'s parts as the next writer may reuse them (as the runner hands them over)."""
    return {run: (folder / part, file_sha256(folder / part)) for part, run in w.runs.items()}


def test_a_new_item_changes_only_the_part_it_falls_in(tmp_path, monkeypatch):
    """Parts end after CUT_MIN_ROWS rows at an item whose key says so: an item put in the
    middle of the run of items changes the part it falls in, and every part after it
    names the same run and holds the same bytes as before; given the first version's
    runs, the second links those parts (same inode) rather than writing them."""
    monkeypatch.setattr(parts, "CUT_MIN_ROWS", 6)
    items_ = [(_key(k % 3 == 2, k), 10 * k) for k in range(12)]  # a cut key every 3rd item
    first = tmp_path / "v1" / "t"
    w1 = _write_items(first, items_)
    before = sorted(first.iterdir())
    assert [pq.read_metadata(p).num_rows for p in before] == [9, 9, 9, 9]
    grown = items_[:4] + [(_key(False, 99), 990)] + items_[4:]  # into the second part
    runs = _reusable(first, w1)
    assert len(runs) == 4
    second = tmp_path / "v2" / "t"
    w = _write_items(second, grown, reuse=runs)
    after = sorted(second.iterdir())
    assert [pq.read_metadata(p).num_rows for p in after] == [9, 12, 9, 9]
    assert w.reused == 3
    for old, new in ((0, 0), (2, 2), (3, 3)):
        assert after[new].read_bytes() == before[old].read_bytes()
        assert after[new].stat().st_ino == before[old].stat().st_ino
    fresh = tmp_path / "fresh" / "t"
    _write_items(fresh, grown)  # the same bytes as a version written from nothing
    assert [p.read_bytes() for p in sorted(fresh.iterdir())] == [p.read_bytes() for p in after]


def test_a_changed_previous_part_is_written_again(tmp_path, monkeypatch):
    """A previous part whose bytes no longer match its version's checksum, or that is gone,
    is not linked: the part is encoded again from the items."""
    monkeypatch.setattr(parts, "CUT_MIN_ROWS", 6)
    items_ = [(_key(k % 3 == 2, k), 10 * k) for k in range(6)]
    first = tmp_path / "v1" / "t"
    w1 = _write_items(first, items_)
    before = sorted(first.iterdir())
    runs = _reusable(first, w1)
    good = before[0].read_bytes()
    data = bytearray(good)
    data[len(data) // 2] ^= 0xFF
    before[0].write_bytes(bytes(data))
    w = _write_items(tmp_path / "v2" / "t", items_, reuse=runs)
    assert w.reused == 1
    assert (tmp_path / "v2" / "t" / before[0].name).read_bytes() == good
    before[1].unlink()
    w = _write_items(tmp_path / "v3" / "t", items_, reuse=runs)
    assert w.reused == 0
    assert [p.read_bytes() for p in sorted((tmp_path / "v3" / "t").iterdir())] == \
        [p.read_bytes() for p in sorted((tmp_path / "v2" / "t").iterdir())]


def test_dictionary_held_text_reads_back_as_the_declared_strings(tmp_path):
    """However a text column is held (plain or dictionary, any index width), a file
    declares the schema itself: pyarrow and polars readers both see plain strings and
    the field metadata, and the values are those handed over."""
    plain, held = _table("abc", 0, 7, False), _table("abc", 0, 7, True)
    assert pa.types.is_dictionary(held.schema.field("id").type)
    f = tmp_path / "x.parquet"
    f.write_bytes(parts.parquet_bytes(held, SCHEMA))
    back = pq.read_table(f)
    assert back.schema.equals(SCHEMA, check_metadata=True)
    assert back.equals(plain)
    assert pl.read_parquet(f).schema == {"id": pl.String, "i": pl.Int64, "name": pl.String}


def test_linked_parts_keep_their_bytes_and_the_order(tmp_path):
    """A big table that is a file already becomes a part by a hard link (the same bytes,
    not re-encoded), between parts gathered from small tables, in the order given."""
    big = tmp_path / "big.parquet"
    big.write_bytes(parts.parquet_bytes(_table("b", 100, 50, True), SCHEMA))
    w = parts.PartWriter(tmp_path / "t", SCHEMA)
    w.add(_table("a", 0, 3, False))
    w.add(_table("a", 3, 2, True))  # plain and dictionary-held tables gather into one part
    w.add_file(big)
    w.add(_table("c", 200, 4, True))
    w.close()
    files = sorted((tmp_path / "t").iterdir())
    assert [p.name for p in files] == ["part-00000.parquet", "part-00001.parquet", "part-00002.parquet"]
    assert files[1].stat().st_ino == big.stat().st_ino  # linked, never rewritten
    t = read_table(tmp_path, "t", SCHEMA)
    assert t["i"].to_pylist() == [0, 1, 2, 3, 4, *range(100, 150), 200, 201, 202, 203]
    assert t["id"].to_pylist() == ["a"] * 5 + ["b"] * 50 + ["c"] * 4
    for p in files:
        assert pq.read_schema(p).equals(SCHEMA, check_metadata=True)


def _runner(tmp_path: Path, corpus: Path) -> Runner:
    """A runner whose items run in this process (so a patched LINK_ROWS holds there)."""
    return Runner(STAGES, RunOptions(warehouse=tmp_path / "wh", corpus=corpus, quiet=True,
                                     executor=ExecutorSpec(workers=1)), echo=lambda s: None)


def test_big_item_tables_are_written_once_and_linked_into_the_version(tmp_path, monkeypatch):
    """With every item table big (LINK_ROWS = 1), each item's table is one parquet file
    that the version holds as one of its parts (the same inode): the bytes written when
    the demo was parsed are the stage's output. The table read back is the same as
    through the gathering path, and a second run finds everything cached."""
    corpus = write_corpus(tmp_path / "corpus", n=3)
    gathered = _runner(tmp_path / "g", corpus)
    gathered.run(["load"])
    monkeypatch.setattr(items, "LINK_ROWS", 1)
    linked = _runner(tmp_path / "l", corpus)
    linked.run(["load"])

    def version(r: Runner) -> Path:
        return r.wh.version_dir("load", r.wh.latest_version("load"))

    folder = version(linked)
    assert read_table(folder, "numbers").equals(read_table(version(gathered), "numbers"))
    part_inodes = {p.stat().st_ino for p in (folder / "numbers").iterdir()}
    item_files = list((linked.wh.root / "_items" / "load").rglob("numbers.parquet"))
    assert len(item_files) == 3 and {p.stat().st_ino for p in item_files} == part_inodes
    assert not list((gathered.wh.root / "_items" / "load").rglob("numbers.parquet"))
    again = _runner(tmp_path / "l", corpus).run(["load"])
    assert [r.state for r in again] == ["cached"]


def test_an_item_of_the_old_format_is_parsed_again(tmp_path):
    """Items written by an older framework (IPC only, no ``format``) are not trusted: the
    next run that needs them parses those files again rather than misreading them."""
    corpus = write_corpus(tmp_path / "corpus", n=2)
    _runner(tmp_path, corpus).run(["load"])
    metas = list((Warehouse(tmp_path / "wh").root / "_items" / "load").rglob(items.ITEM_META))
    meta = json.loads(metas[0].read_text())
    del meta["format"]
    metas[0].write_text(json.dumps(meta))
    assert items.read_item_meta(metas[0].parent) is None
    (corpus / "f9.txt").write_text("1 2 3")  # a new file: the stage runs again
    res = _runner(tmp_path, corpus).run(["load"])
    assert res[0].warnings[0] == "2 of 3 files parsed, 1 from cache"
    assert items.read_item_meta(metas[0].parent)["format"] == items.ITEM_FORMAT


def test_small_item_tables_share_one_checked_file(tmp_path):
    """An item's small tables are IPC streams in one file (one write and one open per demo),
    listed with their checksum: a corrupted byte there and that file is parsed again, and
    the version is built from the same rows."""
    corpus = write_corpus(tmp_path / "corpus", n=2)
    first = _runner(tmp_path, corpus)
    first.run(["load"])
    folders = sorted(p.parent for p in (first.wh.root / "_items" / "load").rglob(items.ITEM_META))
    assert len(folders) == 2
    for f in folders:
        assert sorted(p.name for p in f.iterdir()) == sorted([ITEM_TABLES_FILE, items.ITEM_META])
        meta = items.read_item_meta(f)
        assert set(meta["streams"]) == {"numbers"} and ITEM_TABLES_FILE in meta["files"]
    before = read_table(first.wh.version_dir("load", first.wh.latest_version("load")), "numbers")
    blob = folders[0] / ITEM_TABLES_FILE
    data = bytearray(blob.read_bytes())
    data[len(data) // 2] ^= 0xFF
    blob.write_bytes(bytes(data))
    assert items.read_item_meta(folders[0]) is None
    (corpus / "f9.txt").write_text("1 2 3")  # a new file: the stage runs again
    again = _runner(tmp_path, corpus)
    res = again.run(["load"])
    assert res[0].warnings[0] == "2 of 3 files parsed, 1 from cache"
    after = read_table(again.wh.version_dir("load", again.wh.latest_version("load")), "numbers")
    assert after.slice(0, before.num_rows).equals(before) and after.num_rows == before.num_rows + 3


def _version_files(r: Runner) -> dict[str, str]:
    """The checksums a version's manifest lists for its tables (the recording aside)."""
    folder = r.wh.version_dir("load", r.wh.latest_version("load"))
    files = json.loads((folder / "manifest.json").read_text())["files"]
    return {k: v for k, v in files.items() if not k.endswith(".rrd")}


def test_the_parts_do_not_depend_on_the_order_jobs_end_in(tmp_path, monkeypatch):
    """The gather takes each item as soon as it and all before it are done (a pool's jobs
    end in any order): with the jobs reported in reverse, some items cached and some
    tables linked, the version's files are byte for byte those of an in-order run. The
    manifest's checksums (those of linked parts taken from their items, not read again)
    are the files' own."""
    from pipeline import runner as runner_module

    monkeypatch.setattr(items, "LINK_ROWS", 4)  # f1..: 5 rows, linked; a 3-row file gathered
    corpus = write_corpus(tmp_path / "corpus", n=4)
    (corpus / "f0.txt").write_text("1 2 3")
    in_order = _runner(tmp_path / "a", corpus)
    in_order.run(["load"])
    reversed_ = _runner(tmp_path / "b", corpus)
    (tmp_path / "few").mkdir()
    for name in ("f0.txt", "f2.txt"):  # cached when the whole corpus runs
        (tmp_path / "few" / name).write_bytes((corpus / name).read_bytes())
    _runner(tmp_path / "b", tmp_path / "few").run(["load"])
    monkeypatch.setattr(runner_module, "_as_completed", lambda futs: list(futs)[::-1])
    res = reversed_.run(["load"])
    assert res[0].warnings[0] == "2 of 4 files parsed, 2 from cache"
    files = _version_files(reversed_)
    assert files == _version_files(in_order)
    folder = reversed_.wh.version_dir("load", reversed_.wh.latest_version("load"))
    assert sorted(p.name for p in (folder / "numbers").iterdir()) == [
        f"part-{k:05d}.parquet" for k in range(4)]  # gathered f0, then f1..f3 linked
    assert all(file_sha256(folder / rel) == sha for rel, sha in files.items())


def test_the_gather_follows_the_jobs_as_they_end(tmp_path, monkeypatch):
    """Items are gathered while later jobs are still to end, not all after the last (the
    jobs reported in corpus order, as a pool of workers mostly ends them)."""
    from pipeline import runner as runner_module

    events: list[str] = []
    real_add, real_done = items.add_item, runner_module._Gather.done

    def add(writers, folder, meta, item):
        events.append("add")
        real_add(writers, folder, meta, item)

    def done(self, sha, published=True):
        events.append("done")
        real_done(self, sha, published)

    monkeypatch.setattr(items, "add_item", add)
    monkeypatch.setattr(runner_module._Gather, "done", done)
    monkeypatch.setattr(runner_module, "_as_completed", lambda futs: list(futs))
    _runner(tmp_path, write_corpus(tmp_path / "corpus", n=4)).run(["load"])
    assert events == ["done", "add"] * 4


def test_a_rerun_after_a_new_file_links_the_parts_it_did_not_change(tmp_path, monkeypatch):
    """The runner hands the previous version's parts to the gather: after one new file,
    most parts of the new version are the previous version's files (same inode), whose
    items are not even read, and the version is byte for byte the one a fresh warehouse
    builds."""
    monkeypatch.setattr(parts, "CUT_MIN_ROWS", 10)
    monkeypatch.setattr(parts, "CUT_ONE_IN", 2)
    corpus = write_corpus(tmp_path / "corpus", n=24)
    r = _runner(tmp_path / "a", corpus)
    r.run(["load"])
    old = r.wh.version_dir("load", r.wh.latest_version("load")) / "numbers"
    old_inodes = {p.stat().st_ino for p in old.iterdir()}
    assert len(old_inodes) >= 4
    (corpus / "f10b.txt").write_text("7 8 9 10 11 12")  # sorts into the middle
    read, real_table = [], items._Streams.table
    monkeypatch.setattr(items._Streams, "table",
                        lambda self, name: read.append(name) or real_table(self, name))
    r = _runner(tmp_path / "a", corpus)
    res = r.run(["load"])
    assert 0 < len(read) < 12  # only the items of the parts written again are read
    assert res[0].warnings[0] == "1 of 25 files parsed, 24 from cache"
    new = r.wh.version_dir("load", r.wh.latest_version("load")) / "numbers"
    new_inodes = [p.stat().st_ino for p in sorted(new.iterdir())]
    assert len(set(new_inodes) & old_inodes) >= len(new_inodes) - 2
    fresh = _runner(tmp_path / "b", corpus)
    fresh.run(["load"])
    assert _version_files(r) == _version_files(fresh)


def test_a_table_of_few_rows_an_item_ends_its_parts_by_items(tmp_path, monkeypatch):
    """A table of a row or none per demo (demos, errors) never reaches CUT_MIN_ROWS: its
    parts end after CUT_MIN_ITEMS items instead (at a cut key), so that it too is
    written again in part, not whole, after a new demo; items without rows count."""
    monkeypatch.setattr(parts, "CUT_MIN_ITEMS", 3)
    schema = pa.schema([pa.field("i", pa.int64())])
    w = parts.PartWriter(tmp_path / "t", schema)
    for k in range(10):  # a cut key every 2nd item; item 5 has no rows
        rows = [] if k == 5 else [k]
        w.add(pa.table({"i": rows}, schema=schema), _key(k % 2 == 1, k))
    w.close()
    files = sorted((tmp_path / "t").iterdir())
    assert [pq.read_table(p)["i"].to_pylist() for p in files] == [[0, 1, 2, 3], [4, 6, 7], [8, 9]]


@pytest.mark.parametrize("link_rows", [items.LINK_ROWS, 1])
def test_the_parts_holding_some_files_are_found_without_reading_the_others(tmp_path, monkeypatch,
                                                                           link_rows):
    """Each part's span of items is in the manifest: the parts that hold the rows of two
    of 24 files are a few of them, and hold every row of those files (gathered parts, and
    with ``link_rows`` 1 a linked part per file)."""
    monkeypatch.setattr(parts, "CUT_MIN_ROWS", 10)
    monkeypatch.setattr(parts, "CUT_ONE_IN", 2)
    monkeypatch.setattr(items, "LINK_ROWS", link_rows)
    corpus = write_corpus(tmp_path / "corpus", n=24)
    r = _runner(tmp_path, corpus)
    r.run(["load"])
    folder = r.wh.version_dir("load", r.wh.latest_version("load"))
    every = sorted((folder / "numbers").iterdir())
    whole = read_table(folder, "numbers")
    wanted = [file_sha256(corpus / "f3.txt"), file_sha256(corpus / "f17.txt")]
    found = item_parts(folder, "numbers", wanted)
    assert 2 <= len(found) < len(every) // 2 and found == sorted(found)
    rows = pl.scan_parquet([str(p) for p in found]).filter(pl.col("file").is_in(wanted)).collect()
    expected = pl.from_arrow(whole).filter(pl.col("file").is_in(wanted))
    assert rows.sort(["file", "i"]).equals(expected.sort(["file", "i"])) and len(rows) == 10
    assert item_parts(folder, "numbers", ["0" * 64]) == []
    m = json.loads((folder / "manifest.json").read_text())
    del m["spans"]
    (folder / "manifest.json").write_text(json.dumps(m))
    assert item_parts(folder, "numbers", wanted) is None  # an older version: scan them all
