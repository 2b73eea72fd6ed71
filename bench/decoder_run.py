"""The decoder alone, in a fresh process of another checkout: the harness both
``compare_ingest`` and ``bench_ingest_stage`` time a revision's ``read_demo`` with."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

HARNESS = """
import functools, glob, inspect, json, os, sys, time
sys.path.insert(0, os.getcwd())
from stages.demo.reader import read_demo
if "dictionary" in inspect.signature(read_demo).parameters:  # as the ingest stage decodes
    read_demo = functools.partial(read_demo, dictionary=sys.argv[3] == "stage")
paths = sorted(p for p in glob.glob(os.path.join(sys.argv[1], "*")) if p.endswith((".dm2", ".mvd2")))
size = sum(os.path.getsize(p) for p in paths)
for p in paths:
    read_demo(p)
passes = []
for _ in range(int(sys.argv[2])):
    t = time.process_time()
    for p in paths:
        read_demo(p)
    passes.append(time.process_time() - t)
print(json.dumps({"files": len(paths), "bytes": size, "passes_s": passes}))
"""


def decoder_run(checkout: Path, corpus: Path, passes: int, tables: str = "stage") -> dict:
    done = subprocess.run([sys.executable, "-c", HARNESS, str(corpus), str(passes), tables],
                          cwd=checkout, capture_output=True, text=True)
    if done.returncode:
        sys.exit(f"decoding in {checkout} failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])
