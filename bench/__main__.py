"""`make bench`: every benchmark, one JSON line each, in one run."""

from __future__ import annotations

import importlib
import sys
import traceback

BENCHES = ["bench.bench_ingest", "bench.bench_ingest_stage", "bench.bench_ingest_add", "bench.bench_world",
           "bench.bench_cluster", "bench.bench_model",
           "bench.bench_pipeline", "bench.bench_scale", "bench.bench_export"]


def main(names: list[str]) -> int:
    failed = 0
    for mod in names or BENCHES:
        print(f"== {mod}", flush=True)
        try:
            importlib.import_module(mod).main()
        except Exception:  # one broken benchmark does not hide the others
            traceback.print_exc()
            failed += 1
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
