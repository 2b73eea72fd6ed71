"""Coverage and in-game edge success of the navigation graph on every map of a folder.

    PYTHONPATH=. python scripts/nav_report.py ../shared/maps --edges 200
    PYTHONPATH=. python scripts/nav_report.py ../shared/maps --map retro3 --missing

Per map: nodes, moves, build time, the share of deathmatch spawns and items within 32 qu of a
node and within 32 qu of a node of the spawns' component (``nav_coverage``, as the ``world``
stage writes it), and with ``--edges N`` the share of N sampled edges a client completes on a
local q2ded (:mod:`stages.client.navcheck`), and the kinds of the edges it failed. ``--map``
restricts it to the named maps; ``--missing`` lists each spawn and item off the spawns'
component (where it rests, its nearest node and the nearest node of the spawns' component).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import polars as pl

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stages.client.navcheck import check_edges, success_rate  # noqa: E402
from stages.client.swim import in_water  # noqa: E402
from stages.maps.bsp import open_bsp, parse_entities  # noqa: E402
from stages.maps.brushents import nav_hull  # noqa: E402
from stages.maps.mesh import build_mesh  # noqa: E402
from stages.maps.navtables import nav_tables  # noqa: E402
from stages.maps.tables import entity_tables  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("maps", type=Path)
    ap.add_argument("--edges", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--map", action="append", default=[], help="only this map (repeatable)")
    ap.add_argument("--missing", action="store_true", help="list what is not home")
    args = ap.parse_args()
    missing = []
    print("| map | nodes | moves | s | spawns near | spawns home | items near | items home "
          "| edges ok | failed (kind: n) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    paths = sorted(args.maps.glob("*.bsp"))
    unknown = sorted(set(args.map) - {p.stem for p in paths})
    if unknown:
        print(f"nav_report: no {', '.join(f'{m}.bsp' for m in unknown)} in {args.maps}",
              file=sys.stderr)
    for path in paths:
        name = path.stem
        if args.map and name not in args.map:
            continue
        bsp = open_bsp(path.read_bytes(), str(path))
        ents, _ = parse_entities(bsp)
        t0 = time.perf_counter()
        et = entity_tables(name, ents)
        hull, bents = nav_hull(bsp, ents)
        tables, graph, home = nav_tables(name, hull, build_mesh(bsp, ents), et["spawns"],
                                         et["items"], bents)
        secs = time.perf_counter() - t0
        cov = pl.from_arrow(tables["nav_coverage"])
        share = {}
        for what in ("spawn", "item"):
            c = cov.filter(pl.col("what") == what)
            share[what] = ((c["distance"] <= 32).mean(), c["home"].mean())
        rate, failed = "", ""
        if args.edges:
            runs = check_edges(path, graph, n=args.edges, seed=args.seed, liquid=in_water(hull))
            rate = f"{success_rate(runs):.3f} of {sum(r.placed for r in runs)}"
            bad = Counter(r.kind for r in runs if r.placed and not r.reached)
            failed = ", ".join(f"{k}: {n}" for k, n in sorted(bad.items()))
        print(f"| {name} | {len(graph.xyz)} | {len(graph.src)} | {secs:.1f} "
              f"| {share['spawn'][0]:.2f} | {share['spawn'][1]:.2f} | {share['item'][0]:.2f} "
              f"| {share['item'][1]:.2f} | {rate} | {failed} |", flush=True)
        if args.missing:
            missing += _missing(name, cov, graph, home)
    for line in missing:
        print(line)


def _missing(name: str, cov: pl.DataFrame, graph, home: int) -> list[str]:
    """One line per spawn or item off the spawns' component ``home``: its nearest node
    (component, distance) and the nearest node of ``home`` (distance, height above it)."""
    mine = graph.xyz[graph.component == home]
    out = []
    for r in cov.filter(~pl.col("home")).iter_rows(named=True):
        what = f"{name} {r['what']} {r['classname']} entity {r['entity']}"
        if r["node"] < 0 or not len(mine):
            out.append(f"{what}: " + ("the map has no nodes" if r["node"] < 0 else
                                      f"the spawns' component {home} has no nodes"))
            continue
        at = graph.xyz[r["node"]]
        d = np.linalg.norm(mine - at, axis=1)
        j = int(np.argmin(d))
        out.append(f"{what}: node {np.round(at).tolist()} ({r['distance']:.0f} qu, component "
                   f"{r['component']} of {int((graph.component == r['component']).sum())}), "
                   f"home node {np.round(mine[j]).tolist()} {d[j]:.0f} qu away, "
                   f"{at[2] - mine[j][2]:+.0f} qu above it")
    return out


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
