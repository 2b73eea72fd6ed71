"""The model artifact: a map's fitted controllers and next-waypoint models as a folder that
loads alone.

The ``model`` stage writes one folder per map in its version folder::

    <map>/model.json   format, map, parameters, training demos, figures
    <map>/arrays.npz   the fitted arrays of both controllers and of ``next_waypoint``

``next_waypoint`` (format 2 on; None in a format-1 folder; format 3 adds the nearest item spots
per kind that ``bc``'s availability reads) holds the map's ``ppm`` and ``bc``
(:mod:`.next_waypoint`), fitted on all its demos as the evaluate stage fits them per fold;
which one evaluate recommends for the map is in its ``report.md``::

    >>> cand, p = m.next_waypoint.distribution("bc", [7, 12], {"health": 40})  # doctest: +SKIP

Loading needs neither the warehouse nor polars tables, so the client, the arena
and the views read it from here, not from the stage::

    >>> from stages.learn.artifact import load                 # doctest: +SKIP
    >>> m = load("warehouse/model/<version>/q2rdm2")            # doctest: +SKIP
    >>> m.policy.decide(state=12, prev_action=3)                # doctest: +SKIP
    Decision(state=12, next_state=40, primitive=17, fallback=False)
    >>> m.potential_field.step(node=100, situation=2)           # doctest: +SKIP
    Step(node=101, flag='')
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .bayes_policy import BayesPolicy
from .next_waypoint import NextWaypoint
from .potential_field import PotentialField

FORMAT_VERSION = 3  # 3: next_waypoint's nearest spots per kind (availability); 2: next_waypoint (ppm, bc)
READS = (1, 2, 3)
MODEL_JSON, ARRAYS_NPZ = "model.json", "arrays.npz"


@dataclass
class Model:
    """A fitted map model: ``policy`` (2005), ``potential_field`` (2004), ``meta``, and the
    next-waypoint models (``ppm``, ``bc``; None where the map had no change to learn from)."""

    policy: BayesPolicy
    potential_field: PotentialField
    meta: dict = field(default_factory=dict)
    next_waypoint: NextWaypoint | None = None

    def to_files(self) -> dict[str, bytes]:
        """{file name: bytes} of the artifact folder."""
        buf = io.BytesIO()
        nw = self.next_waypoint
        np.savez_compressed(buf, **self.policy.to_arrays(), **self.potential_field.to_arrays(),
                            **(nw.to_arrays() if nw is not None else {}))
        meta = {**self.meta, "format_version": FORMAT_VERSION, "arrays": ARRAYS_NPZ,
                "policy": self.policy.to_meta(), "potential_field": self.potential_field.to_meta(),
                "next_waypoint": nw.to_meta() if nw is not None else None}
        return {MODEL_JSON: json.dumps(meta, indent=2, sort_keys=True).encode(),
                ARRAYS_NPZ: buf.getvalue()}

    def save(self, folder: str | Path) -> Path:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        for name, data in self.to_files().items():
            (folder / name).write_bytes(data)
        return folder / MODEL_JSON


def load(path: str | Path) -> Model:
    """Load a model from its folder or its ``model.json`` (no warehouse needed)."""
    path = Path(path)
    if path.is_dir():
        path = path / MODEL_JSON
    meta = json.loads(path.read_text())
    if meta.get("format_version") not in READS:
        raise ValueError(f"{path}: model format {meta.get('format_version')}, "
                         f"this code reads {', '.join(map(str, READS))}")
    with np.load(path.parent / meta["arrays"]) as z:
        arrays = {k: z[k] for k in z.files}
    nw = meta.get("next_waypoint")
    return Model(BayesPolicy.from_arrays(arrays, meta["policy"]),
                 PotentialField.from_arrays(arrays, meta["potential_field"]), meta,
                 NextWaypoint.from_arrays(arrays, nw) if nw else None)
