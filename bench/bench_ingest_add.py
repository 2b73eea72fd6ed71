"""One demo added to a corpus already ingested: what `pipeline run ingest` costs then.

The corpus is ``--per-source`` prefixes of each of the shared corpus's four largest
recordings (as ``bench_ingest_stage`` makes them; 160 each by default: 640 demos,
127 MB), ingested once, untimed. Then each round adds one new demo (a prefix of
``3zb2ctf.dm2``, a recording the corpus does not hold, of a length no other round
uses) and runs `pipeline run ingest` again in a fresh process, with every core as a
user runs it: its wall and CPU seconds, and the manifest's ``run_s`` (the stage: one
demo parsed, the version gathered) and ``log_s`` (its recording). The work that
grows with the corpus is the gather and the checks of the cached items; the parse of
the one new demo does not. Then, with nothing new, the same run again (``cached_s``,
wall: everything cached) and `pipeline status` (``status_s``, wall).

    python -m bench bench.bench_ingest_add
    python -m bench.bench_ingest_add [--rounds 3] [--per-source 160] [--against REV]

``--against REV`` runs the same rounds on REV too (a temporary git worktree, its own
warehouse), the two taking turns, and reports the ratios of their median wall times
(``speedup_wall``, ``speedup_cached``, ``speedup_status``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.bench_ingest_stage import SHARED, block_ends, prefix_corpus, run_stage, skipped
from bench.compare_ingest import worktree

ROOT = Path(__file__).resolve().parents[1]
NEW_SOURCE = "3zb2ctf.dm2"


def new_demo(out: Path, k: int, shared: Path = SHARED) -> Path:
    """The ``k``-th new demo: the first 40 + 20 k blocks of NEW_SOURCE, closed."""
    buf = (shared / NEW_SOURCE).read_bytes()
    ends, marker = block_ends(buf)
    path = out / f"lights-base3-new{k:03d}.dm2"  # (sorts into the middle of the corpus)
    path.write_bytes(buf[:ends[min(40 + 20 * k, len(ends)) - 1]] + marker)
    return path


def run_ingest(checkout: Path, corpus: Path, wh: Path) -> dict:
    """`pipeline run ingest` of ``checkout`` with every core into ``wh``: wall and CPU
    seconds, and the manifest's timings."""
    r = run_stage(checkout, corpus, wh, workers=None)
    latest = (wh / "ingest" / "latest").read_text().strip()
    timings = json.loads((wh / "ingest" / latest / "manifest.json").read_text())["timings"]
    return {"wall_s": r["wall_s"], "cpu_s": r["cpu_s"],
            "run_s": timings.get("run_s", 0.0), "log_s": timings.get("log_s", 0.0)}


def status_s(checkout: Path, corpus: Path, wh: Path) -> float:
    """Wall seconds of `pipeline status` of ``checkout`` on ``wh``."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "pipeline", "status", "--corpus", str(corpus),
                    "--warehouse", str(wh)], cwd=checkout, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--per-source", type=int, default=160)
    ap.add_argument("--against", help="a git revision to compare with, in the same run")
    args = ap.parse_args(argv or [])
    if not SHARED.is_dir():
        return skipped("bench_ingest_add")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base = prefix_corpus(tmp / "corpus", per_source=args.per_source)
        mb = sum(p.stat().st_size for p in base) / 1e6
        checkouts = {"this": ROOT}
        with contextlib.ExitStack() as stack:
            if args.against:
                checkouts[args.against] = stack.enter_context(worktree(args.against, tmp / "other"))
            corpora = {}
            for name, checkout in checkouts.items():
                corpora[name] = tmp / f"corpus-{len(corpora)}"
                corpora[name].mkdir()
                for p in base:
                    os.link(p, corpora[name] / p.name)
                run_ingest(checkout, corpora[name], tmp / f"wh-{name}")  # the corpus, untimed
            rounds: dict[str, list[dict]] = {name: [] for name in checkouts}
            for k in range(args.rounds):
                for name, checkout in checkouts.items():
                    new_demo(corpora[name], k)
                    r = run_ingest(checkout, corpora[name], tmp / f"wh-{name}")
                    r["cached_s"] = run_stage(checkout, corpora[name], tmp / f"wh-{name}", None)["wall_s"]
                    r["status_s"] = status_s(checkout, corpora[name], tmp / f"wh-{name}")
                    rounds[name].append(r)
                    print(json.dumps({"checkout": name, "round": k,
                                      **{key: round(v, 2) for key, v in r.items()}}), flush=True)
    res = {"bench": f"bench_ingest_add: one demo added to {len(base)} real-demo prefixes "
                    f"({mb:.1f} MB), pipeline run ingest, every core",
           **{name: {key: round(statistics.median(r[key] for r in rs), 2) for key in rs[0]}
              for name, rs in rounds.items()}}
    if args.against:
        for key in ("wall_s", "cached_s", "status_s"):
            res[f"speedup_{key[:-2]}"] = round(res[args.against][key] / res["this"][key], 2)
    print(json.dumps(res))
    return res


if __name__ == "__main__":
    main(sys.argv[1:])
