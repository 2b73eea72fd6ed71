"""Checksums remembered by inode and ctime: what a run reads again, and what it still sees."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import pytest

from pipeline import hashcache, items, keys, manifest
from pipeline.context import read_table
from pipeline.executor import ExecutorSpec
from pipeline.hashcache import HashCache
from pipeline.runner import RunOptions, Runner
from pipeline.status import status

from . import toy
from .toy import STAGES, write_corpus


@pytest.fixture
def reads(monkeypatch) -> list[Path]:
    """Every file hashed (its bytes read), wherever the framework hashes one; a stat is
    trusted however soon after a change it was taken (the racy window has its own test)."""
    monkeypatch.setattr(hashcache, "RACY_NS", 0)
    seen: list[Path] = []

    def counting(path):
        seen.append(Path(path))
        return keys.file_sha256(path)

    monkeypatch.setattr(hashcache, "file_sha256", counting)  # (every hash goes through it)
    return seen


def _same_size_edit(p: Path) -> None:
    """Change one byte in place and put the mtime back, as a careless tool might."""
    st = p.stat()
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0x01
    p.write_bytes(bytes(data))
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns))


def test_an_unchanged_file_is_read_once(tmp_path, reads):
    f = tmp_path / "a.bin"
    f.write_bytes(b"x" * 1000)
    cache = HashCache(tmp_path / "cache.json")
    first = cache.sha256(f)
    cache.save()
    again = HashCache(tmp_path / "cache.json")  # a later run
    assert again.sha256(f) == first == (keys.file_sha256(f), 1000)
    assert reads == [f]


def test_a_change_that_keeps_size_and_mtime_is_still_seen(tmp_path, monkeypatch):
    """The ctime moves on any write and cannot be set back: the edit is hashed again (the
    racy window off, so that only the ctime can tell)."""
    monkeypatch.setattr(hashcache, "RACY_NS", 0)
    f = tmp_path / "a.bin"
    f.write_bytes(bytes(range(256)) * 4)
    cache = HashCache(tmp_path / "cache.json")
    before, _ = cache.sha256(f)
    mtime = f.stat().st_mtime_ns
    _same_size_edit(f)
    assert f.stat().st_mtime_ns == mtime and f.stat().st_size == 1024
    assert not cache.holds(f, before)
    assert cache.sha256(f)[0] == keys.file_sha256(f) != before


def test_a_file_linked_by_the_run_is_remembered_under_both_names(tmp_path, reads):
    """A hard link moves the ctime of the file; ``remember`` (the run just checked it)
    keeps it trusted, and both names are one entry (the same inode)."""
    f = tmp_path / "item.parquet"
    f.write_bytes(b"y" * 100)
    cache = HashCache(tmp_path / "cache.json")
    sha, _ = cache.sha256(f)
    os.link(f, tmp_path / "part.parquet")
    cache.remember(tmp_path / "part.parquet", sha, linked=True)
    assert cache.holds(f, sha) and cache.holds(tmp_path / "part.parquet", sha)
    assert reads == [f]


def test_a_file_stat_right_after_its_change_is_hashed_again(tmp_path, monkeypatch):
    """A stat taken within the file system's clock tick of a change may miss a second change
    in the same tick: such an entry is not trusted (hashed again, and then seen later than
    the change, trusted); where stamps are whole seconds, the window is two seconds."""
    seen: list[Path] = []
    monkeypatch.setattr(hashcache, "file_sha256", lambda p: seen.append(p) or keys.file_sha256(p))
    f = tmp_path / "a.bin"
    f.write_bytes(b"v")
    ctime = f.stat().st_ctime_ns
    window = hashcache.RACY_COARSE_NS if ctime % 10**9 == 0 else hashcache.RACY_NS
    after = [1_000_000]  # the clock: this long after the change
    monkeypatch.setattr(hashcache.time, "time_ns", lambda: ctime + after[0])
    cache = HashCache(tmp_path / "cache.json")
    cache.sha256(f)
    cache.sha256(f)
    assert seen == [f, f]  # (both stats 1 ms after the write)
    after[0] = window
    cache.sha256(f)  # hashed again: now stamped late enough after the change
    cache.sha256(f)
    assert seen == [f, f, f]
    s = 1_700_000_000 * 10**9  # a file system of whole seconds
    entry = [1, s, s, "0" * 64, str(f), s + hashcache.RACY_NS]
    assert hashcache._racy(entry) and not hashcache._racy(entry[:5] + [s + hashcache.RACY_COARSE_NS])


def test_a_checked_file_that_changed_before_it_is_remembered_is_forgotten(tmp_path, reads):
    """``remember`` after a link trusts a moved ctime, not a moved mtime: a file edited
    between the check and the link is hashed again next time."""
    f = tmp_path / "item.parquet"
    f.write_bytes(b"1234")
    cache = HashCache(tmp_path / "cache.json")
    sha, _ = cache.sha256(f)
    f.write_bytes(b"5678")
    os.link(f, tmp_path / "part.parquet")
    cache.remember(tmp_path / "part.parquet", sha, linked=True)
    assert not cache.holds(f, sha) and reads == [f, f]
    # a file this run wrote, with the stat it had then (no entry to compare with)
    g = tmp_path / "new.parquet"
    g.write_bytes(b"abcd")
    st = g.stat()
    os.utime(g, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # changed since
    cache.remember(g, keys.file_sha256(g), (st.st_ino, st.st_size, st.st_mtime_ns))
    assert not cache.holds(g, "0" * 64) and reads[-1] == g  # forgotten: hashed
    st = g.stat()
    cache.remember(g, keys.file_sha256(g), (st.st_ino, st.st_size, st.st_mtime_ns))
    n = len(reads)
    assert cache.holds(g, keys.file_sha256(g)) and len(reads) == n  # remembered: not hashed


def test_trust_off_reads_every_file(tmp_path, reads):
    f = tmp_path / "a.bin"
    f.write_bytes(b"z")
    HashCache(tmp_path / "cache.json").sha256(f)
    HashCache(tmp_path / "cache.json", trust=False).sha256(f)
    assert reads == [f, f]


def test_an_old_or_broken_cache_file_is_ignored(tmp_path, reads):
    f = tmp_path / "a.bin"
    f.write_bytes(b"w")
    path = tmp_path / "cache.json"
    path.write_text(json.dumps({str(f): [1, f.stat().st_mtime_ns, "0" * 64]}))  # format 1
    assert HashCache(path).sha256(f)[0] == keys.file_sha256(f)
    path.write_text("{not json")
    assert HashCache(path).sha256(f)[0] == keys.file_sha256(f)
    st = f.stat()
    path.write_text(json.dumps({"format": hashcache.FORMAT, "files": {
        f"{st.st_dev}:{st.st_ino}": [st.st_size, st.st_mtime_ns, st.st_ctime_ns, "0" * 64]}}))
    assert HashCache(path).sha256(f)[0] == keys.file_sha256(f)  # an entry of another shape
    for files in ([], "x", None, {"1:2": {"a": 1}}):
        path.write_text(json.dumps({"format": hashcache.FORMAT, "files": files}))
        cache = HashCache(path)
        assert cache.sha256(f)[0] == keys.file_sha256(f)
        cache.prune()
    assert len(reads) == 7


def test_prune_drops_the_entries_of_files_gone(tmp_path):
    keep, gone = tmp_path / "keep", tmp_path / "gone"
    keep.write_bytes(b"1")
    gone.write_bytes(b"2")
    cache = HashCache(tmp_path / "cache.json")
    cache.sha256(keep), cache.sha256(gone)
    gone.unlink()
    assert cache.prune() == 1
    cache.save()
    assert [e[4] for e in json.loads((tmp_path / "cache.json").read_text())["files"].values()] \
        == [str(keep)]


def _runner(tmp_path: Path, corpus: Path, verify: bool = False) -> Runner:
    """Items run in this process (so a patched LINK_ROWS holds there)."""
    return Runner(STAGES, RunOptions(warehouse=tmp_path / "wh", corpus=corpus, quiet=True,
                                     verify=verify, executor=ExecutorSpec(workers=1)),
                  echo=lambda s: None)


@pytest.mark.parametrize("link_rows", [items.LINK_ROWS, 1])
def test_a_cached_run_and_status_read_no_file_again(tmp_path, reads, monkeypatch, link_rows):
    """After a run, a second run (everything cached: the corpus, each item, each version)
    and ``status`` hash nothing: every file is as the run left it, also the items' files
    that the version took by hard links (``link_rows`` 1: every item table one)."""
    monkeypatch.setattr(items, "LINK_ROWS", link_rows)
    corpus = write_corpus(tmp_path / "corpus", n=5)
    _runner(tmp_path, corpus).run([])
    reads.clear()
    assert {r.state for r in _runner(tmp_path, corpus).run([])} == {"cached"}
    assert {s["state"] for s in status(_runner(tmp_path, corpus))["stages"]} == {"fresh"}
    assert reads == []
    (corpus / "f9.txt").write_text("1 2 3")
    res = _runner(tmp_path, corpus).run(["load"])
    assert res[0].warnings[0] == "1 of 6 files parsed, 5 from cache"
    # the new demo, and the parts the gather wrote (not the cached items it linked)
    assert corpus / "f9.txt" in reads
    assert not [p for p in reads if "_items" in p.parts]


def test_verify_finds_what_the_stat_cannot(tmp_path, monkeypatch):
    """A change below the file system (here: the cache told that the changed file is
    unchanged) passes a normal check; ``--verify`` hashes every byte and finds it."""
    monkeypatch.setattr(hashcache, "RACY_NS", 0)
    corpus = write_corpus(tmp_path / "corpus", n=3)
    r = _runner(tmp_path, corpus)
    r.run([])
    folder = r.wh.version_dir("scale", r.wh.latest_version("scale"))
    f = folder / "scaled.parquet"
    sha = manifest.read_manifest(folder).files["scaled.parquet"]
    _same_size_edit(f)
    forged = HashCache(r.wh.filehash)
    st = f.stat()  # as if the bytes had changed on disk, unseen:
    forged.remember(f, sha, (st.st_ino, st.st_size, st.st_mtime_ns))
    forged.save()
    states = {s["name"]: s for s in status(_runner(tmp_path, corpus))["stages"]}
    assert states["scale"]["state"] == "fresh"
    checked = {s["name"]: s for s in status(_runner(tmp_path, corpus, verify=True))["stages"]}
    assert checked["scale"]["state"] == "stale"
    assert checked["scale"]["reason"] == "checksum mismatch in scaled.parquet"
    res = {x.name: x for x in _runner(tmp_path, corpus, verify=True).run([])}
    assert res["scale"].state == "ran" and res["scale"].reason.startswith("checksum mismatch")


def test_a_corrupt_item_whose_redo_fails_is_neither_gathered_nor_trusted(tmp_path, monkeypatch):
    """A cached item that fails its check is parsed again; if that job raises, its old
    folder (the corrupt one) is not read as if the job had published it: the version goes
    without that file (a warning says so), the item is still found corrupt, and a run
    that needs it parses it again."""
    monkeypatch.setattr(hashcache, "RACY_NS", 0)
    monkeypatch.setattr(items, "LINK_ROWS", 1)  # (each item's table a linked part)
    corpus = write_corpus(tmp_path / "corpus", n=3)
    _runner(tmp_path, corpus).run(["load"])
    part = sorted((tmp_path / "wh" / "_items" / "load").rglob("numbers.parquet"))[0]
    bad = json.loads((part.parent / "item.json").read_text())["sha256"]
    _same_size_edit(part)

    def fails_on_the_bad_one(item, params):
        if item.sha256 == bad:
            raise MemoryError("no memory left")
        return toy.load_item(item, params)

    failing = tuple(dataclasses.replace(s, run_item=fails_on_the_bad_one) if s.name == "load" else s
                    for s in STAGES)
    r = Runner(failing, RunOptions(warehouse=tmp_path / "wh", corpus=corpus, quiet=True,
                                   executor=ExecutorSpec(workers=1)), echo=lambda s: None)
    res = r.run(["load"])
    assert any("MemoryError: no memory left" in w for w in res[0].warnings)
    folder = r.wh.version_dir("load", r.wh.latest_version("load"))
    assert set(read_table(folder, "numbers")["file"].to_pylist()) == \
        {keys.file_sha256(p) for p in corpus.iterdir()} - {bad}
    assert items.read_item_meta(part.parent, HashCache(r.wh.filehash)) is None
    forced = Runner(STAGES, RunOptions(warehouse=tmp_path / "wh", corpus=corpus, quiet=True, force=True,
                                       executor=ExecutorSpec(workers=1)), echo=lambda s: None)
    again = forced.run(["load"])
    assert again[0].state == "ran" and again[0].warnings[0] == "1 of 3 files parsed, 2 from cache"


@pytest.mark.parametrize("when", ["item written", "part checksummed"])
def test_a_file_changed_during_the_run_after_its_checksum_is_not_trusted(tmp_path, monkeypatch,
                                                                         when):
    """A file changed after the run took its checksum and before it remembers it (an item
    file after its worker wrote it; a new part after the manifest listed it, edited with its
    size and mtime restored) is not remembered as holding that checksum: the next check
    hashes it and finds the mismatch."""
    from pipeline import runner as runner_module

    monkeypatch.setattr(hashcache, "RACY_NS", 0)
    monkeypatch.setattr(items, "LINK_ROWS", 1)
    corpus = write_corpus(tmp_path / "corpus", n=3)
    edited: list[Path] = []
    if when == "item written":
        real_done = runner_module._Gather.done

        def done(self, sha, published=True):
            folder = self.wh.item_dir(self.st.name, self.keys[sha])
            if not edited:
                f = folder / "numbers.parquet"
                f.write_bytes(f.read_bytes() + b"x")
                edited.append(f)
            real_done(self, sha, published)

        monkeypatch.setattr(runner_module._Gather, "done", done)
    else:
        real_write = manifest.Manifest.write

        def write(self, folder):
            real_write(self, folder)
            if self.stage == "scale" and not edited:
                _same_size_edit(folder / "scaled.parquet")
                edited.append(folder / "scaled.parquet")

        monkeypatch.setattr(manifest.Manifest, "write", write)
    r = _runner(tmp_path, corpus)
    r.run(["load"] if when == "item written" else ["scale"])
    assert edited
    cache = HashCache(r.wh.filehash)
    if when == "item written":
        assert items.read_item_meta(edited[0].parent, cache) is None
    else:
        folder = r.wh.version_dir("scale", r.wh.latest_version("scale"))
        m = manifest.read_manifest(folder)
        assert manifest.verify(folder, m, cache) == "checksum mismatch in scaled.parquet"
