"""`make all` at corpus scale: 100 and 1,000 synthetic demos in one run, per stage.

    python -m bench bench.bench_scale            # both sizes (writes 1,100 demos first)
    python -m bench.bench_scale 100 1000 5000     # any sizes

Each size is a fresh warehouse and a fresh `pipeline run` subprocess (so start-up
counts as it does for a user), timed wall to wall, with the peak RSS of the
run and its children; the stage seconds are the manifests' `timings.total_s`
(and `log_s`, the recording). A second, cached run of the largest size shows
what a rerun costs. The ratio of the two sizes' seconds shows how each stage
grows with the corpus (linear: 10x for 10x the demos).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STAGES = ("ingest", "world", "extract", "cluster", "graph", "model", "evaluate")


def run(corpus: Path, wh: Path) -> dict:
    t0 = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    subprocess.run([sys.executable, "-m", "pipeline", "run", "--quiet", "--corpus", str(corpus),
                    "--warehouse", str(wh)], check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # max over children so far
    stages = {}
    for s in STAGES:
        latest = wh / s / "latest"
        if latest.is_file():
            m = json.loads((wh / s / latest.read_text().strip() / "manifest.json").read_text())
            stages[s] = round(m["timings"].get("total_s", 0.0) + m["timings"].get("log_s", 0.0), 2)
    return {"wall_s": round(wall, 1), "peak_rss_mb": round(max(peak, before) / 1024, 1),
            "stage_s": stages}


def main(sizes: list[int] | None = None) -> list[dict]:
    from stages.synth.corpus import write_corpus

    sizes = sorted(sizes or [100, 1000])
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        corpus = Path(tmp) / "synth"
        t0 = time.perf_counter()
        paths = write_corpus(corpus, demos=max(sizes), workers=os.cpu_count() or 1)
        print(json.dumps({"bench": "scale: write synthetic demos", "demos": len(paths),
                          "s": round(time.perf_counter() - t0, 1)}), flush=True)
        for n in sizes:
            sub = Path(tmp) / f"c{n}"
            sub.mkdir()
            for p in paths[:n]:
                (sub / p.name).symlink_to(p)
            wh = Path(tmp) / f"wh{n}"
            res = {"bench": f"scale: make all, {n} synthetic demos", "demos": n,
                   "mb": round(sum(p.stat().st_size for p in paths[:n]) / 1e6, 1), **run(sub, wh)}
            print(json.dumps(res), flush=True)
            out.append(res)
        again = run(Path(tmp) / f"c{sizes[-1]}", Path(tmp) / f"wh{sizes[-1]}")
        res = {"bench": f"scale: cached rerun, {sizes[-1]} demos", "wall_s": again["wall_s"],
               "share_of_first": round(again["wall_s"] / out[-1]["wall_s"], 3)}
        print(json.dumps(res), flush=True)
        if len(out) >= 2:
            a, b = out[0], out[-1]
            growth = {s: round(b["stage_s"][s] / a["stage_s"][s], 1)
                      for s in b["stage_s"] if a["stage_s"].get(s)}
            print(json.dumps({"bench": f"scale: growth {a['demos']} -> {b['demos']} demos",
                              "demos_ratio": b["demos"] / a["demos"], "stage_ratio": growth}))
    return out


if __name__ == "__main__":
    main([int(x) for x in sys.argv[1:]] or None)
