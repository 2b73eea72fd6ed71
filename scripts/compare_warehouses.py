"""Every table of two warehouses' latest versions, compared (the note of issue 35).

An every-row ``ingest.entities`` (before ingest version 6) is compared with the
expansion of the other's changes (``stages.demo.expand_entities``).

    PYTHONPATH=. python scripts/compare_warehouses.py BEFORE AFTER
"""

from __future__ import annotations

import sys
from pathlib import Path

import polars as pl

from stages.demo import expand_entities
from tests.helpers.warehouse import latest_tables


def main(before: Path, after: Path) -> int:
    a, b = latest_tables(before), latest_tables(after)
    for t in (a, b):  # changes -> every row
        if "removed" in t.get("ingest.entities", pl.DataFrame()).columns:
            t["ingest.entities"] = expand_entities(t["ingest.entities"], t["ingest.frames"])
        elif "ingest.entities" in t:
            t["ingest.entities"] = (t["ingest.entities"].with_columns(pl.col("demo_id").cast(pl.String))
                                    .sort("demo_id", "frame", "number"))
    diff = sorted(k for k in a.keys() | b.keys() if k not in a or k not in b or not a[k].equals(b[k]))
    print(f"{len(a.keys() | b.keys())} tables compared; differing: {', '.join(diff) or 'none'}")
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]), Path(sys.argv[2])))
