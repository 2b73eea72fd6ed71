"""How human the simulated paths look, next to the held-out humans on the same tasks.

For each agent, its runs from the human's own start (SP 0) are compared with
the humans' walks of the same tasks, on the fold's waypoint graph:

* ``path_length``: qu walked per task (solved or not, up to the time limit);
* ``revisit_rate``: per path, the share of waypoint entries into a waypoint
  already entered on that path (loops, dithering);
* ``turn_angle``: at every pass through a junction (a waypoint with three or
  more observed exits), the angle between the way in and the way out, 0-180
  degrees in the horizontal plane.

Each metric is a distribution; the rows give the Kolmogorov-Smirnov distance
(0 = same distribution, 1 = disjoint) and the 1-Wasserstein distance (in the
metric's units) between agent and humans, with both medians and sample sizes.
"""

from __future__ import annotations

import numpy as np

METRICS = ("path_length", "revisit_rate", "turn_angle")


def path_length(path, xyz: np.ndarray) -> float:
    p = np.asarray(path, np.int64)
    return float(np.linalg.norm(np.diff(xyz[p], axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def revisit_rate(path) -> float:
    p = np.asarray(path, np.int64)
    if len(p) < 2:
        return 0.0
    p = p[np.r_[True, p[1:] != p[:-1]]]
    return float(1.0 - len(np.unique(p)) / len(p))


def turn_angles(path, xyz: np.ndarray, junction: np.ndarray) -> list[float]:
    p = np.asarray(path, np.int64)
    p = p[np.r_[True, p[1:] != p[:-1]]] if len(p) else p
    out = []
    for a, j, b in zip(p[:-2], p[1:-1], p[2:]):
        if junction[j]:
            u, v = xyz[j, :2] - xyz[a, :2], xyz[b, :2] - xyz[j, :2]
            nu, nv = np.linalg.norm(u), np.linalg.norm(v)
            if nu > 0 and nv > 0:
                out.append(float(np.degrees(np.arccos(np.clip(u @ v / (nu * nv), -1.0, 1.0)))))
    return out


def samples(paths: list[list[int]], xyz: np.ndarray, junction: np.ndarray) -> dict[str, list[float]]:
    return {"path_length": [path_length(p, xyz) for p in paths],
            "revisit_rate": [revisit_rate(p) for p in paths],
            "turn_angle": [a for p in paths for a in turn_angles(p, xyz, junction)]}


def distances(model: list[float], human: list[float]) -> dict:
    """KS and W1 distances, medians and sizes of two samples (NaN where one is empty)."""
    from scipy.stats import ks_2samp, wasserstein_distance  # loaded only when used

    out = {"n_model": len(model), "n_human": len(human),
           "model_median": float(np.median(model)) if model else float("nan"),
           "human_median": float(np.median(human)) if human else float("nan")}
    if model and human:
        out.update(ks=float(ks_2samp(model, human).statistic),
                   w1=float(wasserstein_distance(model, human)))
    else:
        out.update(ks=float("nan"), w1=float("nan"))
    return out
