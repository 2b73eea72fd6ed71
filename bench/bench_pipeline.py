"""First vs second `pipeline run` on one corpus: the second must run no stage.

Reports both wall times and their ratio, measured in one process run, each
as a fresh `pipeline` subprocess so interpreter start-up counts as it does for
a user typing `make all` twice.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def timed_run(args: list[str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "pipeline", "run", "--quiet", *args],
                         check=True, capture_output=True, text=True).stdout
    return time.perf_counter() - t0, out


def main(corpus: str | None = None) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        wh = str(Path(tmp) / "wh")
        src = ["--corpus", corpus] if corpus else ["--embedded"]
        if not corpus:  # generate the embedded corpus outside the timing
            subprocess.run([sys.executable, "-c",
                            f"import stages; stages.default_corpus({str(Path(wh) / '_synth')!r})"], check=True)
        first, out1 = timed_run([*src, "--warehouse", wh])
        second, out2 = timed_run([*src, "--warehouse", wh])
    res = {"corpus": corpus or "embedded", "first_s": round(first, 2), "second_s": round(second, 2),
           "ratio": round(second / first, 4), "second_ran": out2.splitlines()[-1]}
    print(json.dumps(res))
    return res


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
