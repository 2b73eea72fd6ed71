"""The next-waypoint models a bot can carry: ``ppm`` and ``bc`` of one map, fitted and saved.

The evaluate stage scores ``ppm`` (:mod:`.ppm`) and ``bc`` (:mod:`.bc` over the
candidate features below) per fold; the model stage fits the same two on all
of a map's demos (``stages.evaluation.next_move.fit_next_waypoint``, the one
fit path) and saves them in the model artifact, so a bot or the bayes agent
can draw P(next waypoint | the last waypoints, the situation) from the model
that evaluate recommends for the map. The features' arithmetic lives here,
not in the evaluation, so a loaded artifact computes them with the same code.

:meth:`NextWaypoint.distribution` answers one step (a bot's question);
``stages.evaluation.move_features.features`` the batch of a fold's steps. Both
end in :func:`candidate_features`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import polars as pl

from .bc import ConditionalLogit
from .ppm import VariableOrderMarkov, history

FEATURES = ("lp_ppm", "lp_kernel", "back", "turn", "visits", "to_health", "to_health_need",
            "to_armor", "to_armor_need", "to_ammo", "to_new_weapon", "to_item_waited")
KINDS = ("health", "armor", "ammo", "any")
MODELS = ("ppm", "bc")
PREFIX = "nw_"  # the artifact's array names
_FLOOR = 1e-12


def _toward(d: np.ndarray, a, b, length: np.ndarray) -> np.ndarray:
    """How much a move from ``a`` to ``b`` shortens the walk ``d`` (per qu moved), in [-2, 2];
    ``d`` of two rows: its rows are the distances before and after."""
    return np.clip((d[a] - d[b]) / length, -2.0, 2.0) if d.ndim == 1 else \
        np.clip((d[0] - d[1]) / length, -2.0, 2.0)


def candidate_features(xyz: np.ndarray, kinds: np.ndarray, weapon_dist: np.ndarray, h1: np.ndarray,
                       h2: np.ndarray, dst: np.ndarray, p: np.ndarray, base: np.ndarray,
                       visits: np.ndarray, health: np.ndarray, armor: np.ndarray,
                       lacks: np.ndarray | None, since: np.ndarray) -> np.ndarray:
    """(rows, len(FEATURES)) of candidate moves ``h1 -> dst`` (``h2``: the waypoint before,
    -1 none), from ``ppm``'s ``p`` and the kernel's ``base``, the times ``dst`` was entered
    before in the life (``visits``), the player's ``health``, ``armor``, the weapons it lacks
    (``lacks`` (rows, w) over ``weapon_dist``'s rows, None: no weapon spots) and the seconds
    since its last pickup (``since``): one value per row each."""
    move = xyz[dst] - xyz[h1]
    length = np.maximum(np.linalg.norm(move, axis=1), 1.0)
    heading = np.where(h2[:, None] >= 0, xyz[h1] - xyz[np.maximum(h2, 0)], 0.0)
    turn = (heading * move).sum(1) / np.maximum(np.linalg.norm(heading, axis=1) * length, 1e-9)
    k = {name: kinds[i] for i, name in enumerate(KINDS)}
    if lacks is not None and len(weapon_dist):
        far = weapon_dist.max(initial=1.0)
        dn = np.where(lacks, weapon_dist[:, h1].T, far).min(1)
        dc = np.where(lacks, weapon_dist[:, dst].T, far).min(1)
        new_weapon = _toward(np.stack([dn, dc]), None, None, length)
    else:
        new_weapon = np.zeros(len(dst))
    to_health = _toward(k["health"], h1, dst, length)
    to_armor = _toward(k["armor"], h1, dst, length)
    return np.column_stack([
        np.log(np.maximum(p, _FLOOR)), np.log(np.maximum(base, _FLOOR)),
        (dst == h2).astype(np.float64), turn, np.log1p(visits),
        to_health, to_health * np.clip(1 - health / 100, 0, 1),
        to_armor, to_armor * np.clip(1 - armor / 100, 0, 1),
        _toward(k["ammo"], h1, dst, length), new_weapon,
        _toward(k["any"], h1, dst, length) * np.log1p(since)])


@dataclass
class NextWaypoint:
    """A map's fitted ``ppm`` and ``bc`` (None: no choice to learn from) with what ``bc``'s
    features read: waypoint positions ``xyz``, walking distances to the nearest item spot of
    each of :data:`KINDS` (``kinds``, (4, n)) and to each weapon's (``weapons``,
    ``weapon_dist`` (w, n))."""

    ppm: VariableOrderMarkov
    bc: ConditionalLogit | None
    xyz: np.ndarray
    kinds: np.ndarray
    weapons: list[str]
    weapon_dist: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def models(self) -> tuple[str, ...]:
        return MODELS if self.bc is not None else MODELS[:1]

    def distribution(self, model: str, recent: list[int] | tuple[int, ...], status: dict | None = None,
                     since_s: float = 0.0, visits: dict[int, int] | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
        """(candidates, probabilities) of the next waypoint after ``recent`` (the waypoints
        walked, the current one last) by ``model`` (``ppm`` or ``bc``; ``bc`` also reads
        ``status``: ``health``, ``armor``, ``inventory``, the seconds since the last pickup
        and ``visits``, the entries into each waypoint in this life). Empty where the current
        waypoint has no candidate."""
        if model not in self.models:
            raise ValueError(f"next-waypoint model {model!r} is not in this artifact: {self.models}")
        h = [int(w) for w in list(recent)[::-1][:max(self.ppm.order_, 2)]]  # h1, h2, ...
        cols = history(self.ppm.order_)
        q = pl.DataFrame({c: [int(h[i]) if i < len(h) else None] for i, c in enumerate(cols)},
                         schema={c: pl.Int64 for c in cols})
        probs = self.ppm.predict_proba(q)
        dst = probs["dst"].to_numpy()
        if model == "ppm" or not len(dst):
            return dst, probs["p"].to_numpy()
        status = status or {}
        n = len(dst)
        h1 = np.full(n, h[0], np.int64)
        h2 = np.full(n, h[1] if len(h) > 1 else -1, np.int64)
        inv = set(status.get("inventory", ()))
        lacks = np.tile([w not in inv for w in self.weapons], (n, 1)) if self.weapons else None
        seen = visits or {}
        x = candidate_features(
            self.xyz, self.kinds, self.weapon_dist, h1, h2, dst, probs["p"].to_numpy(),
            probs["base"].to_numpy(), np.array([float(seen.get(int(d), 0)) for d in dst]),
            np.full(n, float(status.get("health", 100.0))), np.full(n, float(status.get("armor", 0.0))),
            lacks, np.full(n, float(since_s)))
        return dst, self.bc.predict_proba(x, np.zeros(n, np.int64))

    # ---- the artifact -------------------------------------------------

    def to_arrays(self) -> dict[str, np.ndarray]:
        m = self.ppm.moves_
        out = {f"{PREFIX}{c}": m[c].fill_null(-1).to_numpy().astype(np.int64)
               for c in (*history(self.ppm.order_), "dst")}
        b = self.ppm.base_
        out |= {f"{PREFIX}base_src": b["h1"].to_numpy(), f"{PREFIX}base_dst": b["dst"].to_numpy(),
                f"{PREFIX}base_p": b["base"].to_numpy(), f"{PREFIX}xyz": self.xyz,
                f"{PREFIX}kinds": self.kinds, f"{PREFIX}weapon_dist": self.weapon_dist}
        if self.bc is not None:
            out[f"{PREFIX}bc_coef"] = self.bc.coef_
        return out

    def to_meta(self) -> dict:
        return {**self.meta, "models": list(self.models), "ppm_order": self.ppm.order_,
                "ppm_discounts": [list(d) for d in self.ppm.discounts_], "ppm_seed": self.ppm.seed,
                "weapons": list(self.weapons), "features": list(FEATURES)}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict) -> NextWaypoint:
        order = int(meta["ppm_order"])
        ppm = VariableOrderMarkov(max_order=order, seed=int(meta.get("ppm_seed", 0)))
        cols = {c: pl.Series(c, arrays[f"{PREFIX}{c}"]) for c in (*history(order), "dst")}
        moves = pl.DataFrame(cols).with_columns(
            pl.when(pl.col(c) >= 0).then(pl.col(c)).alias(c) for c in history(order))
        ppm.moves_ = moves.with_columns(group=pl.lit(""))
        ppm.base_ = pl.DataFrame({"h1": arrays[f"{PREFIX}base_src"], "dst": arrays[f"{PREFIX}base_dst"],
                                  "base": arrays[f"{PREFIX}base_p"]})
        ppm.order_ = order
        ppm.discounts_ = tuple(tuple(float(x) for x in d) for d in meta["ppm_discounts"])
        ppm.inner_nll_ = []
        bc = None
        if f"{PREFIX}bc_coef" in arrays:
            bc = ConditionalLogit()
            bc.coef_, bc.intercept_, bc.n_iter_ = np.asarray(arrays[f"{PREFIX}bc_coef"]), 0.0, 0
        rest = {k: v for k, v in meta.items() if k not in ("models", "ppm_order", "ppm_discounts",
                                                           "ppm_seed", "weapons", "features")}
        return cls(ppm, bc, arrays[f"{PREFIX}xyz"], arrays[f"{PREFIX}kinds"], list(meta["weapons"]),
                   arrays[f"{PREFIX}weapon_dist"], rest)
