"""jitcache: compiled decoders are rebuilt when a constant they froze in changes."""

from __future__ import annotations

import shutil
from pathlib import Path

from stages.demo import jitcache

HERE = Path(jitcache.__file__).parent


def _copy_sources(tmp_path: Path) -> Path:
    for name in jitcache.SOURCES:
        shutil.copy(HERE / name, tmp_path / name)
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    return cache


def _fake_compiled(cache: Path) -> list[Path]:
    files = [cache / "dm2_fast.scan-180.py311.nbi", cache / "dm2_fast.scan-180.py311.1.nbc",
             cache / "tablekernels.split_entities-52.py311.nbi"]
    for f in files:
        f.write_bytes(b"compiled")
    return files


def test_cache_is_kept_while_the_sources_stay_the_same(tmp_path: Path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    cache = _copy_sources(tmp_path)
    jitcache.drop_if_stale(tmp_path)  # first look: stamps the sources
    files = _fake_compiled(cache)
    other = cache / "protocol.cpython-311.pyc"
    other.write_bytes(b"bytecode")
    assert jitcache.drop_if_stale(tmp_path) is False
    assert all(f.exists() for f in files)


def test_a_changed_constant_drops_the_compiled_modules_only(tmp_path: Path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    cache = _copy_sources(tmp_path)
    jitcache.drop_if_stale(tmp_path)
    files = _fake_compiled(cache)
    other = cache / "protocol.cpython-311.pyc"
    other.write_bytes(b"bytecode")
    proto = tmp_path / "protocol.py"
    proto.write_text(proto.read_text() + "\nUPDATE_BACKUP_EXTRA = 1\n")
    assert jitcache.drop_if_stale(tmp_path) is True
    assert not any(f.exists() for f in files) and other.exists()
    assert jitcache.drop_if_stale(tmp_path) is False  # stamped again: nothing more to drop
