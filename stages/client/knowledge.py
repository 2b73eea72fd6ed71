"""What a bot knows of one map: the model artifact plus the prototypes it is keyed by.

The model folder (``stages.learn.artifact.load``) holds the two controllers; the
bot also needs what they are indexed by, which the artifact does not carry:

* situation prototypes (cluster ``situations``: health, armor, held items):
  which potential field applies;
* state prototypes (cluster ``states``: x, y, z, has_weapon, armor): the
  2005 policy's state, for ``motion="eq4"``;
* movement primitives (extract ``primitives``: yaw/pitch change per frame,
  forward/side/up speed in the view frame): the motions the bot executes.

:func:`from_tables` takes them from tables (the arena reads them upstream);
:func:`beside_model` finds them in the warehouse the model folder sits in: the
model version's manifest names its ``cluster`` version, whose manifest names its
``extract`` version, the very tables the model was fitted on. Anything missing
degrades, it never fails: no situations -> the field's ``explore`` fallback, no
primitives -> direct steering, no states -> eq. 4 off.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.context import read_table
from pipeline.layout import Warehouse
from pipeline.manifest import read_manifest

from ..learn.artifact import MODEL_JSON, Model, load


@dataclass
class Knowledge:
    model: Model
    map: str
    waypoints: np.ndarray  # (n, 3) qu, the field's node coordinates
    primitives: np.ndarray | None = None  # (k, 5): yaw, pitch, forward, side, up
    situation_ids: np.ndarray | None = None
    situation_items: list[str] | None = None  # item dimensions after health and armor
    situation_vectors: np.ndarray | None = None  # scaled: health/scale, armor/scale, items
    situation_scale: float = 100.0
    state_ids: np.ndarray | None = None
    state_coords: np.ndarray | None = None  # (n, 5) standardised x, y, z, has_weapon, armor
    state_scale: np.ndarray | None = None
    notes: tuple[str, ...] = ()
    nav: object | None = None  # stages.client.navigate.Navigator of the map, when world has one

    @property
    def primitive_scale(self) -> np.ndarray:
        """Spread of (yaw change, pitch change, forward, side) over the primitives: the units
        of the nearest-primitive cost."""
        sd = self.primitives[:, :4].std(axis=0)
        return np.where(sd > 0, sd, 1.0)

    def nearest_waypoint(self, xyz: np.ndarray) -> int:
        d = self.waypoints - np.asarray(xyz, float)
        d[:, 2] *= 2.0  # another floor is farther than the same distance on this one
        return int(np.argmin((d ** 2).sum(axis=1)))

    def situation(self, health: float, armor: float, items: set[str]) -> int | None:
        """Nearest situation prototype in cluster's space, None without prototypes."""
        if self.situation_vectors is None or not len(self.situation_vectors):
            return None
        v = np.array([health / self.situation_scale, armor / self.situation_scale]
                     + [1.0 if it in items else 0.0 for it in self.situation_items])
        return int(self.situation_ids[np.argmin(((self.situation_vectors - v) ** 2).sum(axis=1))])

    def nearest_state(self, xyz: np.ndarray, has_weapon: bool, armor: float) -> int:
        """Nearest state prototype (standardised like the policy's fallback), -1 without any."""
        if self.state_coords is None or not len(self.state_coords):
            return -1
        v = np.array([*np.asarray(xyz, float), float(has_weapon), float(armor)]) / self.state_scale
        return int(self.state_ids[np.nanargmin(((self.state_coords - v) ** 2).sum(axis=1))])

    def counts(self) -> dict[str, int]:
        """How many primitives, situation and state prototypes the bot plays with."""
        return {"primitives": _len(self.primitives), "situations": _len(self.situation_ids),
                "states": _len(self.state_ids)}


def _len(a: np.ndarray | None) -> int:
    return 0 if a is None else len(a)


def from_tables(model: Model, map_name: str, primitives: pl.DataFrame | None = None,
                situations: pl.DataFrame | None = None, states: pl.DataFrame | None = None,
                situation_scale: float = 100.0) -> Knowledge:
    """Knowledge from the model and (optional) extract/cluster tables (any maps: filtered)."""
    notes = []
    k = Knowledge(model, map_name, np.asarray(model.potential_field.coords_, float),
                  situation_scale=situation_scale)
    if primitives is not None and len(primitives):
        k.primitives = (primitives.sort("primitive")
                        .select("yaw", "pitch", "forward", "side", "up").to_numpy().astype(float))
    else:
        notes.append("no movement primitives: direct steering")
    if situations is not None and "map" in situations.columns:
        situations = situations.filter(pl.col("map") == map_name)
    if situations is not None and len(situations):
        feats = situations["features"][0].to_list()
        vec = np.array(situations["vector"].to_list(), float)
        vec[:, :2] /= situation_scale
        k.situation_ids = situations["situation"].to_numpy()
        k.situation_items, k.situation_vectors = feats[2:], vec
    else:
        notes.append("no situation prototypes: the field explores (pheromone only)")
    if states is not None and "map" in states.columns:
        states = states.filter(pl.col("map") == map_name)
    if states is not None and len(states):
        x = states.select("x", "y", "z", "has_weapon", "armor").to_numpy().astype(float)
        sd = np.nanstd(x, axis=0)
        k.state_scale = np.where(sd > 0, sd, 1.0)
        k.state_ids, k.state_coords = states["state"].to_numpy(), x / k.state_scale
    k.notes = tuple(notes)
    return k


def _upstream(version: Path, stage: str) -> Path | None:
    """The version folder of ``stage`` that the version folder ``version`` was computed
    from, as its manifest records it; None when either manifest is missing."""
    own = read_manifest(version)
    name = own.upstream.get(stage) if own is not None else None
    if not name:
        return None
    folder = Warehouse.of_version(version).version_dir(stage, name)
    return folder if read_manifest(folder) is not None else None


def _table(folder: Path | None, name: str) -> pl.DataFrame | None:
    if folder is None:
        return None
    try:
        return pl.from_arrow(read_table(folder, name))
    except FileNotFoundError:
        return None


def beside_model(model_dir: str | Path) -> Knowledge:
    """Load a model folder and the prototypes of the warehouse it was written in."""
    model_dir = Path(model_dir)
    if model_dir.name == MODEL_JSON:
        model_dir = model_dir.parent
    model = load(model_dir)
    map_name = model.meta.get("map") or model_dir.name
    cluster = _upstream(model_dir.parent, "cluster")  # <warehouse>/model/<version>/<map>
    extract = _upstream(cluster, "extract") if cluster is not None else None
    k = from_tables(model, map_name, primitives=_table(extract, "primitives"),
                    situations=_table(cluster, "situations"), states=_table(cluster, "states"))
    if cluster is None:
        k.notes = (f"{model_dir.parent}: no manifest naming a complete cluster version "
                   "(not a model version folder of a warehouse)", *k.notes)
    return k
