"""A warehouse whose disk fills, mid-ingest or mid-stage: one ``error:`` line and exit 2,
nothing half-written that a later run trusts, and after space is freed a rerun equal to
a run that never stopped (the demos finished before stay cached)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers.warehouse import differences

REPO = Path(__file__).resolve().parents[2]
DEMOS = ("3zb2ctf.dm2", "aqtion-doors-guide.dm2", "libq2-test.dm2", "q2demo-test10.dm2")

pytestmark = [pytest.mark.corpus, pytest.mark.slow]


@pytest.fixture
def disk(tmp_path: Path):
    """A 64 MB tmpfs (needs root: CI runs as root)."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root (CI runs as root)")
    mnt = tmp_path / "disk"
    mnt.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64m", "tmpfs", str(mnt)],
                         capture_output=True, text=True)
    if res.returncode:
        pytest.skip(f"cannot mount a tmpfs: {res.stderr.strip()}")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], check=False)


@pytest.fixture
def corpus(corpus_dir: Path, tmp_path: Path) -> Path:
    out = tmp_path / "corpus"
    out.mkdir()
    for name in DEMOS:
        shutil.copy(corpus_dir / name, out / name)
    return out


def run(wh: Path, corpus: Path, *stages: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline", "run", *stages, "--corpus", str(corpus),
                           "--warehouse", str(wh), "--workers", "1", "--quiet"],
                          cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)},
                          capture_output=True, text=True, timeout=600)


def fill(disk: Path, leave: int) -> Path:
    """A file taking all the free space of ``disk`` but ``leave`` bytes."""
    st = os.statvfs(disk)
    filler = disk / "filler"
    with open(filler, "wb") as f:
        os.posix_fallocate(f.fileno(), 0, st.f_bavail * st.f_frsize - leave)
    return filler


def assert_stopped(res: subprocess.CompletedProcess, stage: str, wh: Path) -> None:
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert re.match(rf"error: {stage}\b.*no space left.*{re.escape(str(wh))}", lines[0]), lines[0]
    assert not any((wh / "_tmp").glob("*"))  # nothing half-written left
    assert not (wh / stage / "latest").exists()


def test_disk_full_mid_ingest(disk: Path, corpus: Path, tmp_path: Path):
    wh = disk / "wh"
    filler = fill(disk, 800 * 1024)  # room for the first demo (~600 KB), not the second
    assert_stopped(run(wh, corpus, "ingest"), "ingest", wh)
    kept = len(list((wh / "_items" / "ingest").glob("*/*/item.json")))
    assert 0 < kept < len(DEMOS)  # it stopped midway, some demos finished
    filler.unlink()
    res = run(wh, corpus, "ingest")
    assert res.returncode == 0, res.stderr
    assert f"{len(DEMOS) - kept} of {len(DEMOS)} files parsed, {kept} from cache" in res.stdout
    assert run(tmp_path / "ref", corpus, "ingest").returncode == 0
    assert differences(wh, tmp_path / "ref") == []


def test_disk_full_mid_stage(disk: Path, corpus: Path, tmp_path: Path):
    wh = disk / "wh"
    assert run(wh, corpus, "ingest").returncode == 0
    filler = fill(disk, 4 * 1024)
    assert_stopped(run(wh, corpus, "ingest", "extract"), "extract", wh)
    filler.unlink()
    res = run(wh, corpus, "ingest", "extract")
    assert res.returncode == 0, res.stderr
    assert re.search(r"^ingest\s+cached", res.stdout, re.M)
    assert run(tmp_path / "ref", corpus, "ingest", "extract").returncode == 0
    assert differences(wh, tmp_path / "ref") == []
