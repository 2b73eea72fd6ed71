"""Benchmark: Neural Gas waypoints and k-means primitives at corpus scale.

Fits :class:`stages.learn.neural_gas.BatchNeuralGas` with 1,100 prototypes to 10^5
and 10^6 synthetic positions (random walks over three floors of a 4,096-qu
map), and the extract stage's k-means primitives (175, MiniBatchKMeans) to
10^6 synthetic action vectors. Target: 10^6 positions x 1,100 prototypes in
under 60 s on one core. Memory is reported two ways: the tracemalloc peak of
numpy/Python allocations during the fit, and the process's peak RSS.
A second row fits 10^6 positions the way the cluster stage does
(``stages.learn.prototypes.fit_job``): on its seeded sample of
``max_fit_rows`` (200k) rows and on all of them, and reports the quantisation
error of both over all 10^6 rows, so the price of the sample is a number.
Run: ``.venv/bin/python -m bench.bench_cluster``.
"""

from __future__ import annotations

import json
import resource
import time
import tracemalloc

import numpy as np

N_PROTOTYPES = 1100
SIZES = (100_000, 1_000_000)
N_ACTIONS = 1_000_000


def positions(n: int, seed: int = 0) -> np.ndarray:
    """Random-walk trajectories (300 qu/s, 10 Hz) on three floors, clipped to the map."""
    rng = np.random.default_rng(seed)
    walks = 100
    heading = np.cumsum(rng.normal(0, 0.3, (walks, n // walks)), axis=1)
    step = 30.0 * np.stack([np.cos(heading), np.sin(heading)], -1)
    start = rng.uniform(0, 4096, (walks, 1, 2))
    xy = np.abs((start + np.cumsum(step, axis=1)) % 8192 - 4096)    # reflect at the walls
    z = np.repeat(rng.integers(0, 3, walks) * 256.0, n // walks).reshape(walks, -1, 1)
    return np.concatenate([xy, z], -1).reshape(-1, 3)


def actions(n: int, seed: int = 1) -> np.ndarray:
    """yaw/pitch changes (deg) and forward/side/up velocities (qu/s) of a plausible spread."""
    rng = np.random.default_rng(seed)
    return np.c_[rng.laplace(0, 5, n), rng.laplace(0, 1, n), rng.choice([0, 150, 300], n) + rng.normal(0, 30, n),
                 rng.choice([-300, 0, 300], n, p=[0.2, 0.6, 0.2]) + rng.normal(0, 30, n),
                 np.where(rng.random(n) < 0.1, rng.normal(0, 200, n), 0.0)].astype(np.float32)


def _timed(fn):
    """(result, wall s, CPU s of this process, tracemalloc peak MiB).

    CPU seconds are the one-core figure for the single-threaded NG fit even when
    the machine is shared; k-means may use several threads (CPU > wall then).
    """
    tracemalloc.start()
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    dt, dc = time.perf_counter() - t, time.process_time() - c
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return out, dt, dc, peak / 2**20


def _defaults(stage: str):
    """A stage's default parameters, through the stage registry (not the stage module)."""
    import stages

    return next(s for s in stages.STAGES if s.name == stage).params()


def main() -> dict:
    from stages.learn.neural_gas import BatchNeuralGas
    from stages.learn.primitives import fit_primitives

    BatchNeuralGas(4, max_iter=2).fit(positions(1000))                 # compile outside the timing
    res: dict = {"bench": "cluster", "prototypes": N_PROTOTYPES, "target_1e6_s": 60.0}
    for n in SIZES:
        x = positions(n)
        ng, dt, dc, peak = _timed(lambda: BatchNeuralGas(N_PROTOTYPES, random_state=0).fit(x))
        res[f"ng_{n:.0e}_s"] = round(dt, 2)
        res[f"ng_{n:.0e}_cpu_s"] = round(dc, 2)
        res[f"ng_{n:.0e}_epochs"] = ng.n_iter_
        res[f"ng_{n:.0e}_dead"] = int((ng.wins_ == 0).sum())
        res[f"ng_{n:.0e}_peak_mib"] = round(peak, 1)
    a = actions(N_ACTIONS)
    warnings: list[str] = []
    (prims, labels), dt, dc, peak = _timed(lambda: fit_primitives(
        a.astype(np.float64), np.ones(len(a), bool), k=_defaults("extract").n_primitives,
        warn=warnings.append))
    centers = prims.centers
    res.update({"kmeans_1e6_actions_s": round(dt, 2), "kmeans_1e6_actions_cpu_s": round(dc, 2),"kmeans_primitives": len(centers),
                "kmeans_peak_mib": round(peak, 1),
                "max_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)})
    print(json.dumps(res))
    print(json.dumps(subsample_row()))
    return res


def subsample_row(n: int = 1_000_000) -> dict:
    """QE over all ``n`` rows: the cluster stage's subsample fit against the full fit."""
    import dataclasses

    from stages.learn.prototypes import FitJob, fit_job

    x = positions(n)
    alive = np.ones(len(x), bool)
    out: dict = {"bench": "cluster: subsample vs full fit", "rows": n, "prototypes": N_PROTOTYPES}
    defaults = _defaults("cluster")
    for name, cap in (("subsample", defaults.max_fit_rows), ("full", 0)):
        p = dataclasses.replace(defaults, max_fit_rows=cap)
        t = time.perf_counter()
        r = fit_job(FitJob("bench", "waypoint", x, alive, N_PROTOTYPES, p))
        out[f"{name}_fit_rows"] = r.fit_rows
        out[f"{name}_s"] = round(time.perf_counter() - t, 1)
        out[f"{name}_qe_all"] = round(float(r.qe_all), 1)
    out["qe_ratio"] = round(out["subsample_qe_all"] / out["full_qe_all"], 4)
    out["time_ratio"] = round(out["full_s"] / out["subsample_s"], 1)
    return out


if __name__ == "__main__":
    main()
