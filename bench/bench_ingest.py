"""Ingest speed and memory: MB/s per core and peak RSS, on the shared and a synthetic corpus.

Decoding is measured in a fresh process per corpus (``stages.demo.reader.bench_ingest``,
CPU time, so per core); memory growth is checked by decoding the first 100 and all
1,000 synthetic demos in separate processes: peak RSS must not grow with the count.
The whole ingest *stage* (decode + parquet + cache, all cores) is timed on the
1,000-demo corpus through `pipeline run ingest`.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "corpus"
DECODE = ("import json, sys; from stages.demo.reader import bench_ingest; "
          "paths = [l for l in open(sys.argv[1]).read().split(chr(10)) if l]; "
          "print(json.dumps(bench_ingest(paths, repeat=int(sys.argv[2]))))")


def decode(paths: list[Path], repeat: int = 1) -> dict:
    with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False) as fh:
        fh.write("\n".join(map(str, paths)))
    out = subprocess.run([sys.executable, "-c", DECODE, fh.name, str(repeat)], check=True,
                         capture_output=True, text=True).stdout
    os.unlink(fh.name)
    r = json.loads(out.strip().splitlines()[-1])
    return {k: round(v, 2) if isinstance(v, float) else v for k, v in r.items()}


def main() -> None:
    if SHARED.is_dir():
        paths = sorted(p for p in SHARED.iterdir() if p.suffix in (".dm2", ".mvd2"))
        print(json.dumps({"bench": "decode shared corpus x10", **decode(paths, repeat=10)}))
    else:
        print(json.dumps({"bench": "decode shared corpus", "skipped": "needs ../shared/corpus"}))
    from stages.demo.synth import bench_corpus

    with tempfile.TemporaryDirectory() as tmp:
        corpus = Path(tmp) / "synth"
        t0 = time.perf_counter()
        paths = bench_corpus(corpus, demos=1000, workers=os.cpu_count() or 1)
        print(json.dumps({"bench": "write 1000 synthetic demos", "s": round(time.perf_counter() - t0, 1),
                          "mb": round(sum(p.stat().st_size for p in paths) / 1e6, 1)}))
        small, full = decode(paths[:100]), decode(paths)
        print(json.dumps({"bench": "decode 100 synthetic", **small}))
        print(json.dumps({"bench": "decode 1000 synthetic", **full,
                          "rss_growth_1000_vs_100": round(full["peak_rss_mb"] / small["peak_rss_mb"], 3)}))
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "pipeline", "run", "ingest", "--quiet", "--corpus", str(corpus),
                        "--warehouse", str(Path(tmp) / "wh")], check=True, capture_output=True)
        wall = time.perf_counter() - t0
        mb = sum(p.stat().st_size for p in paths) / 1e6
        print(json.dumps({"bench": "pipeline run ingest, 1000 synthetic demos", "workers": os.cpu_count(),
                          "wall_s": round(wall, 1), "mb_per_s_wall": round(mb / wall, 2)}))


if __name__ == "__main__":
    main()
