"""Whole runs with the default workers: this checkout against a revision, in one run.

What a user types (`pipeline run`, one process per core by default) on a fresh warehouse,
each checkout in turn for ``rounds`` rounds: the shared corpus with its maps (every stage),
then ingest alone on the 160 real-demo prefixes of ``bench_ingest_stage``. Reports the wall
time of each run and each stage's seconds as the run prints them, medians over the rounds,
and this checkout's speedup (the revision's time over this one's). Needs ../shared.

    python -m bench.compare_workers REV [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.bench_ingest_stage import SHARED, prefix_corpus
from bench.compare_ingest import ROOT, worktree

MAPS = SHARED.parent / "maps"
_STAGE_LINE = re.compile(r"^(\w+)\s+ran\s+\S+\s+([\d.]+) s", re.M)


def timed_run(checkout: Path, args: list[str]) -> dict[str, float]:
    """Wall seconds of one `pipeline run` and the seconds of each stage it ran."""
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "pipeline", "run", "--quiet", *args], cwd=checkout,
                         check=True, capture_output=True, text=True).stdout
    wall = time.perf_counter() - t0
    return {"wall_s": wall, **{f"{name}_s": float(s) for name, s in _STAGE_LINE.findall(out)}}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    if not SHARED.is_dir():
        print(json.dumps({"bench": "compare_workers", "skipped": "needs ../shared/corpus"}))
        return
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        prefixes = tmp / "prefixes"
        prefix_corpus(prefixes)
        runs = {"shared corpus, every stage": ["--corpus", str(SHARED), "--maps", str(MAPS)],
                "160 prefixes, ingest": ["ingest", "--corpus", str(prefixes)]}
        with worktree(args.rev, tmp / "other") as other:
            checkouts = {args.rev: other, "this": ROOT}
            for checkout in checkouts.values():  # compiles (or loads) each one's code, untimed
                timed_run(checkout, ["ingest", "--corpus", str(SHARED), "--warehouse", str(tmp / "warm")])
            got: dict[str, dict[str, list[dict]]] = {run: {n: [] for n in checkouts} for run in runs}
            for k in range(args.rounds):
                for j, (run, run_args) in enumerate(runs.items()):
                    for name, checkout in checkouts.items():
                        wh = tmp / f"wh-{j}-{name}-{k}"  # (fresh for every run)
                        r = timed_run(checkout, [*run_args, "--warehouse", str(wh)])
                        got[run][name].append(r)
                        print(json.dumps({"run": run, "checkout": name, **{a: round(b, 2) for a, b in r.items()}}),
                              flush=True)
    for run, by in got.items():
        med = {name: {key: round(statistics.median(r[key] for r in rs), 2) for key in rs[0]}
               for name, rs in by.items()}
        speedup = {key: round(med[args.rev][key] / med["this"][key], 2)
                   for key in med["this"] if med["this"][key]}
        print(json.dumps({"bench": f"compare_workers, {run}: this checkout vs {args.rev}", **med,
                          "speedup": speedup}))


if __name__ == "__main__":
    main()
