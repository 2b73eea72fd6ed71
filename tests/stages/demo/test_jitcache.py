"""jitcache: compiled decoders built from other sources are never loaded."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numba

from stages.demo import jitcache

HERE = Path(jitcache.__file__).parent


def _copy_sources(tmp_path: Path) -> Path:
    for name in jitcache.SOURCES:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(HERE / name, tmp_path / name)
    return tmp_path


def test_the_cache_folder_follows_every_source_the_compiled_code_depends_on(tmp_path: Path):
    src = _copy_sources(tmp_path)
    env: dict[str, str] = {}
    first = jitcache.cache_dir(src, env)
    assert first == src / "__pycache__" / f"q2imitate-jit-{jitcache.sources_digest(src)}"
    assert jitcache.cache_dir(src, env) == first  # same sources, same folder
    proto = src / "protocol.py"
    proto.write_text(proto.read_text() + "\nUPDATE_BACKUP_EXTRA = 1\n")  # a constant changes
    assert jitcache.cache_dir(src, env) != first


def test_a_user_cache_dir_is_the_base_and_workers_inherit_the_choice(tmp_path: Path):
    (tmp_path / "src").mkdir()
    src = _copy_sources(tmp_path / "src")
    user = {"NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    mine = jitcache.cache_dir(src, user)
    assert mine.parent == tmp_path / "numba"
    # a worker started with the parent's NUMBA_CACHE_DIR lands in the same folder
    assert jitcache.cache_dir(src, {"NUMBA_CACHE_DIR": str(mine)}) == mine


def test_importing_the_decoders_points_numba_there():
    import stages.demo.dm2.scan  # noqa: F401

    assert numba.config.CACHE_DIR == os.environ["NUMBA_CACHE_DIR"]
    assert Path(numba.config.CACHE_DIR).name == f"q2imitate-jit-{jitcache.sources_digest()}"


def test_a_read_only_install_caches_in_the_users_cache_folder(tmp_path: Path, monkeypatch):
    (tmp_path / "src").mkdir()
    src = _copy_sources(tmp_path / "src")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "home-cache"))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(numba.config, "CACHE_DIR", numba.config.CACHE_DIR)  # restored after
    real = jitcache._writable
    monkeypatch.setattr(jitcache, "_writable", lambda p: False if src in p.parents else real(p))
    got = jitcache.use_cache_for_these_sources(src)
    assert got == tmp_path / "home-cache" / "q2imitate" / f"q2imitate-jit-{jitcache.sources_digest(src)}"
    assert numba.config.CACHE_DIR == str(got) and os.environ["NUMBA_CACHE_DIR"] == str(got)
    monkeypatch.setattr(jitcache, "_writable", lambda p: False)
    assert jitcache.use_cache_for_these_sources(src) is None  # nowhere to write: numba decides
