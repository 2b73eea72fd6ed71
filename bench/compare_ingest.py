"""Decode speed of this checkout against another revision, measured in one run.

    python -m bench.compare_ingest d04f223 [--rounds 3] [--passes 10] [--corpus DIR] [--plain]
    python -m bench.compare_ingest d04f223 --stage [--rounds 3] [--duels DIR] [--duel-count N]

The other revision is checked out into a temporary git worktree. Both decode the
same files with the same harness (every file once to warm up, then ``passes``
timed passes, CPU time; the tables as the ingest stage asks for them, or with
``--plain`` as ``read_demo`` gives them by default, where the two differ), in fresh processes taking turns, so a machine that
speeds up or slows down during the run affects both alike. Prints one JSON line
per process and a summary: the ratio of the median passes (and of the fastest),
and each round's median, whose spread says how far to trust the ratio. A pass
over the shared corpus takes about 50 ms, so use enough passes and rounds (the
defaults): comparing a checkout with itself gave ratios of 1.05-1.19 with 2
passes in 1-2 rounds.

``--stage`` compares the whole stage instead, as ``bench_ingest_stage`` measures it
(``pipeline run ingest --workers 1`` on 160 real-demo prefixes and on the synthetic duels,
and on one tiny demo for the start-up): each round runs both checkouts in turn, and the
summary gives the ratio of their median marginal throughputs per corpus
(``speedup_prefixes``, ``speedup_duels``), then of their costs per demo
(``per_demo_ratio``, above 1 where this checkout costs less; ``bench_ingest_stage``'s
``per_demo_ms``, one warm process per checkout and round).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from bench.decoder_run import decoder_run as _run

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="git revision to compare with, e.g. a commit or a tag")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--passes", type=int, default=10)
    ap.add_argument("--corpus", type=Path, default=ROOT / ".." / "shared" / "corpus")
    ap.add_argument("--stage", action="store_true", help="the whole stage (bench_ingest_stage)")
    ap.add_argument("--duels", type=Path, default=None,
                    help="with --stage: the duels' folder, written once and reused (default: a temporary one)")
    ap.add_argument("--duel-count", type=int, default=None, help="with --stage: how many duels")
    ap.add_argument("--plain", action="store_true",
                    help="decode to plain text columns (read_demo's default), not as the stage does")
    args = ap.parse_args(argv)
    corpus = args.corpus.resolve()
    with tempfile.TemporaryDirectory() as tmp, worktree(args.rev, Path(tmp) / "other") as other:
        if args.stage:
            _compare_stage(other, args.rev, args.rounds, Path(tmp), args.duels, args.duel_count)
            return
        _run(other, corpus, 1)  # compiles (or loads) the other revision's decoders
        passes: dict[str, list[float]] = {"this": [], args.rev: []}
        rounds: dict[str, list[float]] = {"this": [], args.rev: []}
        for _ in range(args.rounds):
            for name, checkout in ((args.rev, other), ("this", ROOT)):
                r = _run(checkout, corpus, args.passes, "plain" if args.plain else "stage")
                passes[name] += r["passes_s"]
                rounds[name].append(statistics.median(r["passes_s"]))
                print(json.dumps({"checkout": name, "median_pass_s": round(rounds[name][-1], 4),
                                  "mb_per_s_core": round(r["bytes"] / 1e6 / rounds[name][-1], 1)}),
                      flush=True)
        size = r["bytes"]
        summary = {name: {"median_pass_s": round(statistics.median(v), 4),
                          "min_pass_s": round(min(v), 4),
                          "round_medians_s": [round(x, 4) for x in rounds[name]],
                          "mb_per_s_core": round(size / 1e6 / statistics.median(v), 1)}
                   for name, v in passes.items()}
        summary["speedup"] = round(statistics.median(passes[args.rev]) / statistics.median(passes["this"]), 2)
        summary["speedup_min"] = round(min(passes[args.rev]) / min(passes["this"]), 2)
        print(json.dumps({"bench": f"decode {corpus.name}: this checkout vs {args.rev}", **summary}))


@contextmanager
def worktree(rev: str, where: Path) -> Iterator[Path]:
    """Revision ``rev`` checked out at ``where`` (a detached git worktree) while in use."""
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(where), rev],
                   check=True)
    try:
        yield where
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(where)], check=False)


def _compare_stage(other: Path, rev: str, rounds: int, tmp: Path, duels: Path | None = None,
                   n_duels: int | None = None) -> None:
    from bench.bench_ingest_stage import (DUELS, Corpora, per_demo_ms, per_demo_summary, run_stage,
                                          summarize)

    (tmp / "corpora").mkdir()
    c = Corpora(tmp / "corpora", (duels or tmp / "duels").resolve(), n_duels or DUELS)
    for checkout in (other, ROOT):
        run_stage(checkout, c.big)  # compiles (or loads) each checkout's decoders, untimed
    results: dict[str, list[dict]] = {"this": [], rev: []}
    for _ in range(rounds):
        for name, checkout in ((rev, other), ("this", ROOT)):
            r = c.round(checkout)
            results[name].append(r)
            print(json.dumps({"checkout": name, **{k: round(v, 2) for k, v in r.items()}}), flush=True)
    summary = {name: summarize(rs) for name, rs in results.items()}
    for key, name in (("big", "prefixes"), ("duels", "duels")):
        summary[f"speedup_{name}"] = round(summary["this"][f"{key}_mb_per_s_core"]
                                           / summary[rev][f"{key}_mb_per_s_core"], 2)
    # the cost per demo, each checkout in its own warm process, taking turns
    per_demo: dict[str, list[float]] = {"this": [], rev: []}
    for _ in range(rounds):
        for name, checkout in ((rev, other), ("this", ROOT)):
            per_demo[name] += per_demo_ms(checkout, c.one, c.copies, 1)
    for name, ms in per_demo.items():
        summary[name].update(per_demo_summary(ms))
    summary["per_demo_ratio"] = round(summary[rev]["per_demo_ms"] / summary["this"]["per_demo_ms"], 2)
    print(json.dumps({"bench": f"ingest stage, 160 real-demo prefixes ({c.big_mb:.1f} MB) and "
                               f"{len(list(c.duels.glob('*.dm2')))} duels: this checkout vs {rev}",
                      **summary}))


if __name__ == "__main__":
    main()
