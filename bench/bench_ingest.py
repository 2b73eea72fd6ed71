"""Ingest speed and memory: MB/s per core and peak RSS, on the shared and a synthetic corpus.

Decoding is measured in a fresh process per corpus (``measure``, below: CPU time, so
per core), into the tables as the ingest stage asks for them (``read_demo(...,
dictionary=True)``: ids and model names dictionary-encoded) and, for the shared corpus,
also as ``read_demo`` gives them by default (every text column plain); memory growth is
checked by decoding the first 100 and all 1,000 synthetic demos in separate processes:
peak RSS must not grow with the count. The cost of a demo apart from its bytes is that
of 160 copies of the smallest real one (``bench_ingest_stage.tiny_copies``), and
``ceiling_mb_per_s_core_shared_corpus`` the most the decoder could do on the shared
corpus at that cost per demo, were its bytes free. The whole ingest *stage* (decode +
parquet + cache, all cores) is timed on the 1,000-demo corpus through `pipeline run
ingest`; on real demos, one core, by ``bench_ingest_stage``.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT / ".." / "shared" / "corpus"
DECODE = ("import json, sys; from bench.bench_ingest import measure; "
          "paths = [l for l in open(sys.argv[1]).read().split(chr(10)) if l]; "
          "print(json.dumps(measure(paths, repeat=int(sys.argv[2]), dictionary=sys.argv[3] == 'stage', "
          "scan_only=sys.argv[3] == 'scan')))")


def scan(path: Path) -> dict:
    """The compiled scan of one demo and nothing else (no event or table building): the
    floor of the decoder's cost, which the rest of ``read_demo`` adds to. Its ``status``
    is the scan's (OK, END or ERR), as text."""
    import numpy as np
    import pyarrow as pa

    from stages.demo.protocol import GZIP_MAGIC, MVD_MAGIC
    from stages.demo.reader import DEFAULT_MAX_INFLATED_BYTES, inflate

    raw = path.read_bytes()
    buf = inflate(raw, DEFAULT_MAX_INFLATED_BYTES)[0] if raw[:2] == GZIP_MAGIC else raw
    if buf[:4] == MVD_MAGIC:
        from stages.demo.mvd2.scan import PAD, scan_bytes

        status = scan_bytes(np.frombuffer(buf + bytes(PAD), np.uint8), len(buf)).status
    else:
        from stages.demo.dm2.scan import scan_bytes

        status = scan_bytes(buf).status
    return {"demos": pa.table({"status": [f"scan {int(status)}"]})}


def measure(paths: Iterable[str | Path], *, repeat: int = 1, dictionary: bool = True,
            scan_only: bool = False) -> dict:
    """Decode ``paths`` ``repeat`` times in this process; report throughput and memory.

    ``dictionary``: the tables as the ingest stage asks for them (``read_demo``'s option);
    ``scan_only``: run only the compiled scans (``scan``), not the whole decoder.

    ``mb_per_s_core`` is file megabytes (10**6) per second of this process's CPU
    time (so it is per core and not skewed by a loaded machine); ``mb_per_s_wall``
    uses wall time; ``mb_per_s_core_passes`` gives each pass's figure (the spread
    shows how steady the machine was) and ``mb_per_s_core_median_pass`` their median.
    Every file is decoded once before timing, as a worker of a corpus run has done
    after its first demos: the compiled paths are loaded, and the process holds its
    working memory.

    Returns ``{"files", "bytes", "cpu_s", "wall_s", "mb_per_s_core", "mb_per_s_wall",
    "mb_per_s_core_passes", "mb_per_s_core_median_pass", "ms_per_demo", "peak_rss_mb",
    "status"}``.
    """
    from functools import partial

    from stages.demo.reader import read_demo

    read_demo = scan if scan_only else partial(read_demo, dictionary=dictionary)
    paths = [Path(p) for p in paths]
    for p in paths:
        read_demo(p)  # warm-up, outside the timing
    size = sum(p.stat().st_size for p in paths)
    statuses: dict[str, int] = {}
    passes = []
    c0, t0 = time.process_time(), time.perf_counter()
    for _ in range(repeat):
        c = time.process_time()
        for p in paths:
            status = read_demo(p)["demos"].column("status")[0].as_py()
            statuses[status] = statuses.get(status, 0) + 1
        passes.append(time.process_time() - c)
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    total = size * repeat
    return {"files": len(paths) * repeat, "bytes": total, "cpu_s": cpu, "wall_s": wall,
            "mb_per_s_core": total / 1e6 / cpu if cpu else float("inf"),
            "mb_per_s_wall": total / 1e6 / wall if wall else float("inf"),
            "mb_per_s_core_passes": [round(size / 1e6 / c, 1) if c else float("inf") for c in passes],
            "mb_per_s_core_median_pass": size / 1e6 / sorted(passes)[len(passes) // 2]
            if passes and sorted(passes)[len(passes) // 2] else float("inf"),
            "ms_per_demo": 1e3 * cpu / max(len(paths) * repeat, 1),
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "status": statuses}


def decode(paths: list[Path], repeat: int = 1, tables: str = "stage") -> dict:
    with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False) as fh:
        fh.write("\n".join(map(str, paths)))
    out = subprocess.run([sys.executable, "-c", DECODE, fh.name, str(repeat), tables], check=True,
                         capture_output=True, text=True, cwd=ROOT).stdout
    os.unlink(fh.name)
    r = json.loads(out.strip().splitlines()[-1])
    return {k: round(v, 2) if isinstance(v, float) else v for k, v in r.items()}


def main() -> None:
    if SHARED.is_dir():
        paths = sorted(p for p in SHARED.iterdir() if p.suffix in (".dm2", ".mvd2"))
        whole = decode(paths, repeat=10)
        print(json.dumps({"bench": "decode shared corpus x10", **whole}))
        print(json.dumps({"bench": "decode shared corpus x10, plain text columns",
                          **decode(paths, repeat=10, tables="plain")}))
        scans = decode(paths, repeat=10, tables="scan")
        # what of the decoder's cost is its compiled scans (the decoder's line above)
        print(json.dumps({"bench": "decode shared corpus x10, compiled scans alone", **scans,
                          "decoder_mb_per_s_core_median_pass": whole["mb_per_s_core_median_pass"],
                          "scans_share_of_decoder": round(whole["mb_per_s_core_median_pass"]
                                                          / scans["mb_per_s_core_median_pass"], 2)}))
        with tempfile.TemporaryDirectory() as tmp:
            from bench.bench_ingest_stage import tiny_copies

            tiny = decode(tiny_copies(Path(tmp), shared=SHARED), repeat=5)
        # the cost of a demo apart from its bytes (of the median pass), and the most it
        # leaves the shared corpus's line above
        per_demo_ms = tiny["bytes"] / tiny["files"] / 1e3 / tiny["mb_per_s_core_median_pass"]
        print(json.dumps({"bench": "decode 160 copies of the tiny demo x5 (the cost per demo)", **tiny,
                          "per_demo_ms_median_pass": round(per_demo_ms, 2),
                          "ceiling_mb_per_s_core_shared_corpus": round(
                              whole["bytes"] / whole["files"] / 1e3 / per_demo_ms, 1)}))
    else:
        print(json.dumps({"bench": "decode shared corpus", "skipped": "needs ../shared/corpus"}))
    from stages.synth.corpus import bench_corpus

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
