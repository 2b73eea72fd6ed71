"""`pipeline export` of a 1,000-demo synthetic warehouse, both formats: wall time and peak RSS.

    python -m bench bench.bench_export                    # writes the corpus and builds its
                                                          # warehouse up to cluster first
    python -m bench.bench_export WAREHOUSE CORPUS         # an existing warehouse

The corpus is `bench_scale`'s (1,000 synthetic demos, seed 0); the warehouse is built by
`pipeline run cluster` (what the export reads), outside the timing. Each export is a fresh
`pipeline export` subprocess, timed wall to wall (start-up included, as a user sees it),
with the peak RSS of that process and its pool (`ru_maxrss` of the children, taken before
and after: a larger earlier child would hide a smaller one, so each format runs in a
subprocess of its own that measures itself).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

MEASURE = """
import resource, subprocess, sys, time
t0 = time.perf_counter()
subprocess.run(sys.argv[1:], check=True, capture_output=True)
wall = time.perf_counter() - t0
print(wall, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
"""


def export(wh: Path, corpus: Path, fmt: str, out: Path, workers: int | None = None) -> dict:
    cmd = [sys.executable, "-m", "pipeline", "export", "--format", fmt, "--out", str(out),
           "--warehouse", str(wh), "--corpus", str(corpus)]
    if workers:
        cmd += ["--workers", str(workers)]
    res = subprocess.run([sys.executable, "-c", MEASURE, *cmd], check=True, capture_output=True,
                         text=True)
    wall, rss_kb = res.stdout.split()
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return {"wall_s": round(float(wall), 2), "peak_rss_mb": round(int(rss_kb) / 1024, 1),
            "mb_written": round(size / 1e6, 1)}


def build(root: Path) -> tuple[Path, Path]:
    from stages.synth.corpus import write_corpus

    corpus = root / "synth"
    write_corpus(corpus, demos=1000, workers=os.cpu_count() or 1)
    wh = root / "wh"
    subprocess.run([sys.executable, "-m", "pipeline", "run", "cluster", "--quiet", "--corpus",
                    str(corpus), "--warehouse", str(wh)], check=True, capture_output=True)
    return wh, corpus


def main(argv: list[str] | None = None) -> list[dict]:
    argv = argv or []
    with tempfile.TemporaryDirectory() as tmp:
        wh, corpus = (Path(argv[0]), Path(argv[1])) if len(argv) >= 2 else build(Path(tmp))
        frames = _state_rows(wh)
        out = []
        for fmt in ("lerobot", "episodes"):
            res = {"bench": f"export: --format {fmt}, 1,000-demo warehouse", "states_rows": frames,
                   **export(wh, corpus, fmt, Path(tmp) / f"out-{fmt}")}
            print(json.dumps(res), flush=True)
            out.append(res)
    return out


def _state_rows(wh: Path) -> int:
    m = json.loads((wh / "extract" / (wh / "extract" / "latest").read_text().strip()
                    / "manifest.json").read_text())
    return m["tables"]["states"]["rows"]


if __name__ == "__main__":
    main(sys.argv[1:])
