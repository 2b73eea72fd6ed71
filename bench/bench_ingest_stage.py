"""The whole ingest stage as a user runs it: `pipeline run ingest --workers 1`, against its
own decoder on the same files.

Two corpora. *Prefixes*: 160 prefixes of the four largest recordings of the shared corpus
(40 each: the first ``ceil((40 + j) * blocks / 80)`` blocks, j = 1..40, so 51-100% of the
recording, closed with the end marker: 160 distinct contents). *Duels*: 200 full-length
synthetic demos, ``pipeline synth --demos 200 --frames 12000`` (about 1 MB each; written
once into ``--duels DIR`` and reused when it holds them). Each run is a fresh ``pipeline``
process on a fresh warehouse, so imports, the compiled-code cache load and the recording
count as they do for a user. A run on one tiny demo of each format (``libq2-test.dm2`` and
the first prefix of the .mvd2, so that it loads the same compiled decoders) measures that
fixed start-up; the stage's *marginal* throughput is (MB of the corpus - MB of the tiny
one) / (CPU s of its run - CPU s of the tiny run), CPU time of the pipeline process (with
``--workers 1`` the items run in it), so per core. Peak RSS is that process's. Runs take
turns (tiny, prefixes, duels) for ``rounds`` rounds; the figures are medians. Right after
each stage run the decoder alone (``read_demo`` as the stage calls it, in memory, a fresh
process, one untimed pass then ``DECODER_PASSES``) decodes the same files, so each round
pairs the two on a machine whose speed drifts by up to 2x within minutes: per corpus,
``stage_mb_per_s_core``, ``decoder_mb_per_s_core`` (medians of the rounds) and
``stage_over_decoder``, the median of the rounds' own ratios (the issue asks for at least
0.5; ``*_ratio_rounds`` lists them).

The stage's cost per demo, apart from its bytes (``per_demo_ms``): one warm process runs
the stage on 12 distinct copies of the tiny .dm2 (``tiny_copies``), then on ``COPIES``
more, fresh warehouses, in turns; the difference over the extra demos is what each
costs (decoding its header, configstrings and few frames, publishing its item,
gathering it into the parts). Both runs draw the same 12 demos (the recording's
``MAX_DEMOS``, first by path), so the recording's cost is not counted per demo. Two
figures follow from it, on the prefixes: ``ceiling_mb_per_s_core``, the most the stage
could do with that cost per demo were every byte free (their MB over 160 demos' cost),
and ``bytes_mb_per_s_core``, the marginal throughput with those per-demo costs taken
out (what the bytes themselves cost).

    python -m bench bench.bench_ingest_stage
    python -m bench.bench_ingest_stage [--rounds 3] [--checkout DIR] [--duels DIR] [--duel-count N]
                                       [--no-per-demo]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import struct
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from stages.demo.protocol import Svc
from stages.views.ingest import MAX_DEMOS

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT / ".." / "shared" / "corpus"
SOURCES = ("lights-base3.dm2", "qase-q2dm1.dm2", "libq2-testduel.dm2", "q2demo-test.mvd2")
TINY = "libq2-test.dm2"
PREFIXES = 40  # per source
DUELS, DUEL_FRAMES = 200, 12000  # pipeline synth --demos 200 --frames 12000
COPIES = 160  # distinct copies of the tiny demo, for the cost per demo ...
DRAWN = MAX_DEMOS  # ... beside as many as the recording draws, in both runs
DECODER_PASSES = 2  # timed decoder passes after each stage run (median)


def block_ends(buf: bytes) -> tuple[list[int], bytes]:
    """Offsets after each block of a .dm2 (i32 lengths, -1 ends) or .mvd2 (magic, u16
    lengths, 0 ends), and the end marker of that format."""
    if buf[:4] == b"MVD2":
        at, fmt, marker, stop = 4, "<H", struct.pack("<H", 0), 0
    else:
        at, fmt, marker, stop = 0, "<i", struct.pack("<i", -1), -1
    width, ends = struct.calcsize(fmt), []
    while at + width <= len(buf):
        (n,) = struct.unpack_from(fmt, buf, at)
        if n == stop or at + width + n > len(buf):
            break
        at += width + n
        ends.append(at)
    return ends, marker


def prefix_corpus(out: Path, shared: Path = SHARED, sources=SOURCES, per_source: int = PREFIXES) -> list[Path]:
    """Write the prefixes into ``out``; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in sources:
        buf = (shared / name).read_bytes()
        ends, marker = block_ends(buf)
        stem, ext = name.rsplit(".", 1)
        for j in range(1, per_source + 1):
            k = math.ceil((per_source + j) * len(ends) / (2 * per_source))
            p = out / f"{stem}-{j:02d}.{ext}"
            p.write_bytes(buf[:ends[k - 1]] + marker)
            paths.append(p)
    return paths


def duel_corpus(out: Path, n: int = DUELS, frames: int = DUEL_FRAMES) -> list[Path]:
    """``pipeline synth --demos n --frames frames --out out``, unless ``out`` holds them."""
    from stages.synth.corpus import write_corpus

    have = sorted(out.glob("*.dm2")) if out.is_dir() else []
    if len(have) == n and (out / ".frames").is_file() and (out / ".frames").read_text() == str(frames):
        return have
    shutil.rmtree(out, ignore_errors=True)
    paths = write_corpus(out, n, frames=frames, workers=os.cpu_count() or 1)
    (out / ".frames").write_text(str(frames))
    return paths


def tiny_copies(out: Path, n: int = COPIES, shared: Path = SHARED) -> list[Path]:
    """``n`` distinct copies of the tiny demo in ``out``: copy k has one more block before
    its end marker, k ``svc_nop`` bytes, which decode to nothing. So they make the same
    tables and differ only in their content hash (the demo_id)."""
    buf = (shared / TINY).read_bytes()
    ends, marker = block_ends(buf)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in range(1, n + 1):
        p = out / f"copy-{k:03d}.dm2"
        p.write_bytes(buf[:ends[-1]] + struct.pack("<i", k) + bytes([Svc.NOP]) * k + marker)
        paths.append(p)
    return paths


WARM = """
import json, sys, tempfile, time
from pipeline.cli import app
def run(corpus):
    with tempfile.TemporaryDirectory() as wh:
        t = time.process_time()
        app(["run", "ingest", "--workers", "1", "--quiet", "--corpus", corpus, "--warehouse", wh],
            standalone_mode=False)
        return time.process_time() - t
one, many, rounds = sys.argv[1], sys.argv[2], int(sys.argv[3])
run(one)
print(json.dumps([[run(one), run(many)] for _ in range(rounds)]))
"""


def per_demo_ms(checkout: Path, one: Path, many: Path, rounds: int = 3) -> list[float]:
    """CPU ms the stage of ``checkout`` spends per demo (``many``: the copies in ``one`` and
    more), in one warm process: a round's (many - one) over the extra demos."""
    done = subprocess.run([sys.executable, "-c", WARM, str(one), str(many), str(rounds)],
                          cwd=checkout, capture_output=True, text=True)
    if done.returncode:
        sys.exit(f"pipeline run ingest in {checkout} failed:\n{done.stderr[-2000:]}")
    extra = len(list(many.iterdir())) - len(list(one.iterdir()))
    return [(b - a) / extra * 1e3 for a, b in json.loads(done.stdout.splitlines()[-1])]


def per_demo_summary(ms: list[float]) -> dict:
    """The median of rounds of ``per_demo_ms``, and the rounds."""
    return {"per_demo_ms": round(statistics.median(ms), 2), "per_demo_rounds": [round(x, 2) for x in ms]}


def run_stage(checkout: Path, corpus: Path, wh: Path | None = None, workers: int | None = 1) -> dict:
    """One `pipeline run ingest` of ``checkout`` on ``corpus`` (``workers``: None, every
    core) into ``wh`` (None: a fresh warehouse): CPU and wall seconds and peak RSS of that
    process (wait4's usage covers its workers too: its children, waited for)."""
    import time

    with tempfile.TemporaryDirectory() as fresh:
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "pipeline", "run", "ingest",
                                 *(["--workers", str(workers)] if workers else []),
                                 "--quiet", "--corpus", str(corpus), "--warehouse", str(wh or fresh)],
                                cwd=checkout, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        err = proc.stderr.read().decode(errors="replace")
        proc.stderr.close()
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode:
            sys.exit(f"pipeline run ingest in {checkout} failed:\n{err[-2000:]}")
    return {"cpu_s": usage.ru_utime + usage.ru_stime, "wall_s": wall,
            "peak_rss_mb": usage.ru_maxrss / 1024}


def decoder_mb_per_s(checkout: Path, corpus: Path, passes: int = 3) -> float:
    """The decoder alone (``read_demo`` as the stage calls it) on the same files, in a fresh
    process of ``checkout``: MB per CPU second of the median pass."""
    from bench.decoder_run import decoder_run

    r = decoder_run(checkout, corpus, passes)
    return r["bytes"] / 1e6 / statistics.median(r["passes_s"])


def corpus_mb(folder: Path) -> float:
    return sum(p.stat().st_size for p in folder.iterdir() if p.suffix in (".dm2", ".mvd2")) / 1e6


class Corpora:
    """The prefix, duel and tiny corpora (all but the duels in a temporary folder)."""

    def __init__(self, tmp: Path, duels: Path, n_duels: int = DUELS, shared: Path = SHARED) -> None:
        self.big, self.duels, self.tiny = tmp / "prefixes", duels, tmp / "tiny"
        self.one, self.copies = tmp / "one", tmp / "copies"
        prefix_corpus(self.big, shared)
        duel_corpus(self.duels, n_duels)
        self.tiny.mkdir()
        (self.tiny / TINY).write_bytes((shared / TINY).read_bytes())
        for p in self.big.glob("*-01.mvd2"):
            (self.tiny / p.name).write_bytes(p.read_bytes())
        self.one.mkdir()
        for p in tiny_copies(self.copies, DRAWN + COPIES, shared)[:DRAWN]:
            (self.one / p.name).write_bytes(p.read_bytes())
        self.big_mb, self.tiny_mb = corpus_mb(self.big), corpus_mb(self.tiny)
        self.big_files, self.tiny_files = len(list(self.big.iterdir())), len(list(self.tiny.iterdir()))

    def per_demo(self, checkout: Path, rounds: int = 3) -> dict:
        """``per_demo_ms`` of ``checkout`` (median of ``rounds``)."""
        return per_demo_summary(per_demo_ms(checkout, self.one, self.copies, rounds))

    def split(self, med: dict, per_demo: float) -> dict:
        """What the per-demo cost leaves of the stage's marginal figures on the prefixes
        (``med``: the ``summarize`` of its rounds): ``ceiling_mb_per_s_core`` (every byte
        free) and ``bytes_mb_per_s_core`` (the per-demo costs taken out)."""
        extra_s = med["big_cpu_s"] - med["tiny_cpu_s"] - (self.big_files - self.tiny_files) * per_demo / 1e3
        return {"ceiling_mb_per_s_core": round(self.big_mb / (self.big_files * per_demo / 1e3), 1),
                "bytes_mb_per_s_core": round((self.big_mb - self.tiny_mb) / extra_s, 1)
                if extra_s > 0 else float("inf")}

    def round(self, checkout: Path) -> dict:
        """A tiny run, then one of each corpus, each followed by its decoder alone; their
        marginal figures and the decoder's."""
        tiny = run_stage(checkout, self.tiny)
        out = {"tiny_cpu_s": tiny["cpu_s"], "tiny_peak_rss_mb": tiny["peak_rss_mb"]}
        for name, folder in (("big", self.big), ("duels", self.duels)):
            run = run_stage(checkout, folder)
            extra_cpu = run["cpu_s"] - tiny["cpu_s"]
            mb = corpus_mb(folder) - self.tiny_mb
            out.update({f"{name}_cpu_s": run["cpu_s"], f"{name}_wall_s": run["wall_s"],
                        f"{name}_peak_rss_mb": run["peak_rss_mb"],
                        f"{name}_mb_per_s_core": mb / extra_cpu if extra_cpu > 0 else float("inf"),
                        f"{name}_decoder_mb_per_s_core": decoder_mb_per_s(checkout, folder, DECODER_PASSES)})
        return out


def summarize(rounds: list[dict]) -> dict:
    med = {k: round(statistics.median(r[k] for r in rounds), 2) for k in rounds[0]}
    for name in ("big", "duels"):
        med[f"{name}_rounds"] = [round(r[f"{name}_mb_per_s_core"], 1) for r in rounds]
        med[f"{name}_decoder_rounds"] = [round(r[f"{name}_decoder_mb_per_s_core"], 1) for r in rounds]
        med[f"{name}_ratio_rounds"] = [round(r[f"{name}_mb_per_s_core"] / r[f"{name}_decoder_mb_per_s_core"], 2)
                                       for r in rounds]
    return med


def ratios(med: dict) -> dict:
    """Per corpus: the stage's marginal MB/s per core, its decoder's (medians of the rounds),
    and the median of the rounds' ratios (each round's pair measured minutes apart at most)."""
    out = {}
    for key, name in (("big", "prefixes"), ("duels", "duels")):
        out[name] = {"stage_mb_per_s_core": med[f"{key}_mb_per_s_core"],
                     "decoder_mb_per_s_core": med[f"{key}_decoder_mb_per_s_core"],
                     "stage_over_decoder": round(statistics.median(med[f"{key}_ratio_rounds"]), 2)}
    return out


def skipped(bench: str) -> dict:
    """The line of a benchmark of real demos where ``../shared/corpus`` is absent."""
    res = {"bench": bench, "skipped": "needs ../shared/corpus"}
    print(json.dumps(res))
    return res


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--checkout", type=Path, default=ROOT)
    ap.add_argument("--duels", type=Path, default=Path(tempfile.gettempdir()) / "q2imitate-bench-duels",
                    help="folder of the synthetic duels (written once, then reused)")
    ap.add_argument("--duel-count", type=int, default=DUELS, help="how many duels")
    ap.add_argument("--no-per-demo", action="store_true", help="skip the cost per demo")
    args = ap.parse_args(argv or [])
    if not SHARED.is_dir():
        return skipped("bench_ingest_stage")
    with tempfile.TemporaryDirectory() as tmp:
        c = Corpora(Path(tmp), args.duels, args.duel_count)
        run_stage(args.checkout, c.big)  # compiles (or loads) every decoder once, untimed
        rounds = [c.round(args.checkout) for _ in range(args.rounds)]
        per_demo = {} if args.no_per_demo else c.per_demo(args.checkout, args.rounds)
    med = summarize(rounds)
    res = {"bench": "bench_ingest_stage: pipeline run ingest --workers 1 against its decoder, "
                    "160 real-demo prefixes and 200 synthetic duels",
           "files": c.big_files, "mb": round(c.big_mb, 2), "duel_files": len(list(c.duels.glob("*.dm2"))),
           "duel_mb": round(corpus_mb(c.duels), 2), "tiny_mb": round(c.tiny_mb, 3),
           **ratios(med), **med, **per_demo}
    if per_demo:
        res.update(c.split(res, per_demo["per_demo_ms"]))
    print(json.dumps(res))
    return res


if __name__ == "__main__":
    main(sys.argv[1:])
