"""``--maps`` end to end: the world stage in a real run, its key, and the level in recordings."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import stages
from pipeline.context import read_table
from pipeline.params import REPO_PARAMS
from pipeline.recording import summary
from pipeline.runner import RunOptions, Runner

pytestmark = pytest.mark.corpus
GUIDES = ("aqtion-jumping-guide.dm2", "aqtion-doors-guide.dm2")


def runner(wh: Path, corpus: Path, maps: list[Path]) -> Runner:
    opts = RunOptions(warehouse=wh, corpus=corpus, params_file=REPO_PARAMS, quiet=True,
                      inputs={"maps": maps} if maps else {})
    return Runner(stages.STAGES, opts, echo=lambda s: None)


def _rrd(wh: Path, stage: str) -> Path:
    version = (wh / stage / "latest").read_text().strip()
    return wh / stage / version / f"{stage}.rrd"


@pytest.fixture(scope="module")
def guides(tmp_path_factory, corpus_dir, maps_dir):
    corpus = tmp_path_factory.mktemp("guides")
    for g in GUIDES:
        shutil.copy(corpus_dir / g, corpus / g)
    pak_dir = tmp_path_factory.mktemp("baseq2")
    sys.path.insert(0, str(Path(__file__).parent / "stages" / "maps"))
    from bspwriter import write_pak

    (pak_dir / "pak0.pak").write_bytes(write_pak([("maps/urbanjungle.bsp",
                                                   (maps_dir / "urbanjungle.bsp").read_bytes())]))
    return corpus, pak_dir


def test_world_runs_reads_and_is_drawn(guides, maps_dir, tmp_path):
    corpus, pak_dir = guides
    wh = tmp_path / "wh"
    first = {r.name: r for r in runner(wh, corpus, [maps_dir]).run(["world"])}
    assert (first["ingest"].state, first["world"].state) == ("ran", "ran")
    folder = wh / "world" / first["world"].version
    maps = {r["map"]: r["status"] for r in read_table(folder, "maps").to_pylist()}
    assert maps == {"terminal": "ok", "city": "ok"}
    assert sorted(p.name for p in (folder / "meshes").iterdir()) == \
        sorted(f"{r['sha256'][:16]}.npz" for r in read_table(folder, "maps").to_pylist())
    for stage in ("world", "ingest"):  # both recordings hold the level, and rerun loads them
        s = summary(_rrd(wh, stage))
        assert s["/world/terminal/level"]["instances"]["Mesh3D:triangle_indices"] == 13682, stage
        rerun = Path(sys.executable).with_name("rerun")
        res = subprocess.run([str(rerun), "rrd", "verify", str(_rrd(wh, stage))],
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr[-2000:]

    # another --maps folder holding a pak: world reruns (its key holds the files), ingest does not
    again = {r.name: r for r in runner(wh, corpus, [maps_dir, pak_dir]).run(["world"])}
    assert again["ingest"].state == "cached" and again["ingest"].version == first["ingest"].version
    assert again["world"].state == "ran" and again["world"].version != first["world"].version
    # and the same folders once more: nothing to do
    same = {r.name: r.state for r in runner(wh, corpus, [maps_dir, pak_dir]).run(["world"])}
    assert same == {"ingest": "cached", "world": "cached"}
