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
from .item_availability import KINDS, available_walk, taken_of_status
from .ppm import VariableOrderMarkov, _interpolate, history

FEATURES = ("lp_ppm", "lp_kernel", "back", "turn", "visits", "to_health", "to_health_need",
            "to_armor", "to_armor_need", "to_ammo", "to_new_weapon", "to_item_waited")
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
                       lacks: np.ndarray | None, since: np.ndarray, spots: np.ndarray | None = None,
                       taken: np.ndarray | None = None, taken_kind: np.ndarray | None = None
                       ) -> np.ndarray:
    """(rows, len(FEATURES)) of candidate moves ``h1 -> dst`` (``h2``: the waypoint before,
    -1 none), from ``ppm``'s ``p`` and the kernel's ``base``, the times ``dst`` was entered
    before in the life (``visits``), the player's ``health``, ``armor``, the weapons it lacks
    (``lacks`` (rows, w) over ``weapon_dist``'s rows, None: no weapon spots) and the seconds
    since its last pickup (``since``): one value per row each. ``kinds`` (4, K, n) and
    ``spots`` are the nearest spots per kind (:func:`.item_availability.nearest_spots`;
    (4, n) alone: the nearest, availability unknown); ``taken``, ``taken_kind`` (rows, M) the
    spots the row's player emptied itself, which the walks to the kinds skip."""
    move = xyz[dst] - xyz[h1]
    length = np.maximum(np.linalg.norm(move, axis=1), 1.0)
    heading = np.where(h2[:, None] >= 0, xyz[h1] - xyz[np.maximum(h2, 0)], 0.0)
    turn = (heading * move).sum(1) / np.maximum(np.linalg.norm(heading, axis=1) * length, 1e-9)
    kinds = kinds[:, None] if kinds.ndim == 2 else kinds
    spots = np.full(kinds.shape, -1, np.int64) if spots is None else spots
    walk = {name: np.stack([available_walk(kinds, spots, i, h1, taken, taken_kind),
                            available_walk(kinds, spots, i, dst, taken, taken_kind)])
            for i, name in enumerate(KINDS)}
    if lacks is not None and len(weapon_dist):
        far = weapon_dist.max(initial=1.0)
        dn = np.where(lacks, weapon_dist[:, h1].T, far).min(1)
        dc = np.where(lacks, weapon_dist[:, dst].T, far).min(1)
        new_weapon = _toward(np.stack([dn, dc]), None, None, length)
    else:
        new_weapon = np.zeros(len(dst))
    to_health = _toward(walk["health"], None, None, length)
    to_armor = _toward(walk["armor"], None, None, length)
    return np.column_stack([
        np.log(np.maximum(p, _FLOOR)), np.log(np.maximum(base, _FLOOR)),
        (dst == h2).astype(np.float64), turn, np.log1p(visits),
        to_health, to_health * np.clip(1 - health / 100, 0, 1),
        to_armor, to_armor * np.clip(1 - armor / 100, 0, 1),
        _toward(walk["ammo"], None, None, length), new_weapon,
        _toward(walk["any"], None, None, length) * np.log1p(since)])


def _count_dicts(ppm: VariableOrderMarkov) -> tuple[dict, list[tuple[dict, dict]]]:
    """ppm's kernel support per waypoint ``{h1: (dst, base)}`` and, per order, its count
    tables as dicts keyed by ``(hj .. h1[, dst])`` (built from whole columns, not rows)."""
    b = ppm.base_.sort("h1", "dst")
    h1, dst, base = (b[c].to_numpy() for c in ("h1", "dst", "base"))
    cut = np.flatnonzero(np.diff(h1)) + 1
    support = {int(g[0]): (d, p) for g, d, p in zip(np.split(h1, cut), np.split(dst, cut),
                                                     np.split(base, cut)) if len(g)}
    orders = []
    for j, (hw, hh) in enumerate(ppm.counts(), start=1):
        keys = history(j)[::-1]
        hw_keys = hw.select(*keys, "dst").to_numpy().tolist()
        hh_keys = hh.select(*keys).to_numpy().tolist()
        hh_vals = hh.select("c_h", "n1", "n2", "n3").to_numpy().tolist()
        orders.append((dict(zip(map(tuple, hw_keys), hw["c_hw"].to_list())),
                       dict(zip(map(tuple, hh_keys), map(tuple, hh_vals)))))
    return support, orders


def _counts_from_arrays(arrays: dict[str, np.ndarray], order: int) -> list[tuple[pl.DataFrame, pl.DataFrame]]:
    """ppm's count tables (``VariableOrderMarkov.counts``) as :meth:`NextWaypoint.to_arrays`
    saved them."""
    out = []
    for j in range(1, order + 1):
        h = history(j)
        hw_k, hh_k = arrays[f"{PREFIX}hw{j}_keys"], arrays[f"{PREFIX}hh{j}_keys"]
        hh_c = arrays[f"{PREFIX}hh{j}_counts"]
        hw = pl.DataFrame({**{c: hw_k[:, i] for i, c in enumerate(h)}, "dst": hw_k[:, j],
                           "c_hw": arrays[f"{PREFIX}hw{j}_counts"]})
        hh = pl.DataFrame({**{c: hh_k[:, i] for i, c in enumerate(h)},
                           **{c: hh_c[:, i] for i, c in enumerate(("c_h", "n1", "n2", "n3"))}})
        out.append((hw.cast({c: pl.Int64 for c in (*h, "dst")}), hh.cast({c: pl.Int64 for c in h})))
    return out


@dataclass
class NextWaypoint:
    """A map's fitted ``ppm`` and ``bc`` (None: no choice to learn from) with what ``bc``'s
    features read: waypoint positions ``xyz``, walking distances to the nearest item spots of
    each of :data:`KINDS` (``kinds``, (4, K, n), and those spots' waypoints ``spots``; a
    (4, n) ``kinds`` of format 2 is the nearest alone, availability unknown) and to each
    weapon's (``weapons``, ``weapon_dist`` (w, n))."""

    ppm: VariableOrderMarkov
    bc: ConditionalLogit | None
    xyz: np.ndarray
    kinds: np.ndarray
    weapons: list[str]
    weapon_dist: np.ndarray
    meta: dict = field(default_factory=dict)
    spots: np.ndarray | None = None
    _memo: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    _tables: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.kinds = self.kinds[:, None] if self.kinds.ndim == 2 else self.kinds
        if self.spots is None:
            self.spots = np.full(self.kinds.shape, -1, np.int64)

    @property
    def models(self) -> tuple[str, ...]:
        return MODELS if self.bc is not None else MODELS[:1]

    def distribution(self, model: str, recent: list[int] | tuple[int, ...], status: dict | None = None,
                     since_s: float = 0.0, visits: dict[int, int] | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
        """(candidates, probabilities) of the next waypoint after ``recent`` (the waypoints
        walked, the current one last) by ``model`` (``ppm`` or ``bc``; ``bc`` also reads
        ``status``: ``health``, ``armor``, ``inventory``, ``taken``: the player's own pickups
        as ``(item, the spot's waypoint, seconds ago)``, whose spots are empty within the item's
        respawn time; the seconds since the last pickup and ``visits``, the entries into each
        waypoint in this life). Empty where the current waypoint has no candidate."""
        if model not in self.models:
            raise ValueError(f"next-waypoint model {model!r} is not in this artifact: {self.models}")
        h = [int(w) for w in list(recent)[::-1][:max(self.ppm.order_, 2)]]  # h1, h2, ...
        dst, p_ppm, base = self._ppm(tuple(h[:self.ppm.order_]))
        if model == "ppm" or not len(dst):
            return dst, p_ppm
        status = status or {}
        n = len(dst)
        h1 = np.full(n, h[0], np.int64)
        h2 = np.full(n, h[1] if len(h) > 1 else -1, np.int64)
        inv = set(status.get("inventory", ()))
        lacks = np.tile([w not in inv for w in self.weapons], (n, 1)) if self.weapons else None
        seen = visits or {}
        x = candidate_features(
            self.xyz, self.kinds, self.weapon_dist, h1, h2, dst, p_ppm, base, np.array([float(seen.get(int(d), 0)) for d in dst]),
            np.full(n, float(status.get("health", 100.0))), np.full(n, float(status.get("armor", 0.0))),
            lacks, np.full(n, float(since_s)), self.spots,
            *(np.tile(a, (n, 1)) for a in taken_of_status(status.get("taken"), self.spots)))
        return dst, self.bc.predict_proba(x, np.zeros(n, np.int64))

    def _ppm(self, h: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ppm's (candidates, p, kernel base) after the history ``h`` (h1 first): the same
        interpolation as ``VariableOrderMarkov.predict_proba``, its counts looked up in dicts
        (a bot's single step; a join per step costs ~15 ms), remembered per history."""
        if h not in self._memo:
            if self._tables is None:
                self._tables = _count_dicts(self.ppm)
            support, orders = self._tables
            dst, base = support.get(h[0], (np.zeros(0, np.int64), np.zeros(0)))
            stats = []
            for j, (hw, hh) in enumerate(orders, start=1):
                key = h[:j][::-1] if len(h) >= j else None  # the tables' keys are (hj .. h1)
                c_h = hh.get(key, (0, 0, 0, 0)) if key is not None else (0, 0, 0, 0)
                c_hw = [hw.get((*key, int(d)), 0) if key is not None else 0 for d in dst]
                stats.append(np.vstack([np.asarray(c_hw, np.float64),
                                        *[np.full(len(dst), float(v)) for v in c_h]]))
            p = _interpolate(base, stats, self.ppm.discounts_)
            if len(self._memo) >= 100_000:  # histories remembered: bounded
                self._memo.clear()
            self._memo[h] = (dst, p, base)
        return self._memo[h]

    # ---- the artifact -------------------------------------------------

    def to_arrays(self) -> dict[str, np.ndarray]:
        """ppm's count tables per order (``hw{j}``: h1..hj, dst and c(h, w); ``hh{j}``: h1..hj
        and c(h), N1..N3+; int32), which grow with the distinct histories, not with every move."""
        out = {}
        for j, (hw, hh) in enumerate(self.ppm.counts(), start=1):
            h = history(j)  # sorted by key: a group_by's row order follows its threads
            hw, hh = hw.sort(*h, "dst"), hh.sort(*h)
            out |= {f"{PREFIX}hw{j}_keys": hw.select(*h, "dst").to_numpy().astype(np.int32),
                    f"{PREFIX}hw{j}_counts": hw["c_hw"].to_numpy().astype(np.int32),
                    f"{PREFIX}hh{j}_keys": hh.select(*h).to_numpy().astype(np.int32).reshape(-1, j),
                    f"{PREFIX}hh{j}_counts": hh.select("c_h", "n1", "n2", "n3").to_numpy()
                    .astype(np.int32).reshape(-1, 4)}
        b = self.ppm.base_.sort("h1", "dst")
        out |= {f"{PREFIX}base_src": b["h1"].to_numpy(), f"{PREFIX}base_dst": b["dst"].to_numpy(),
                f"{PREFIX}base_p": b["base"].to_numpy(), f"{PREFIX}xyz": self.xyz,
                f"{PREFIX}kinds": self.kinds, f"{PREFIX}spots": self.spots.astype(np.int32),
                f"{PREFIX}weapon_dist": self.weapon_dist}
        if self.bc is not None:
            out[f"{PREFIX}bc_coef"] = self.bc.coef_
        return out

    def to_meta(self) -> dict:
        return {**self.meta, "models": list(self.models), "ppm_order": self.ppm.order_,
                "ppm_discounts": [list(d) for d in self.ppm.discounts_], "ppm_seed": self.ppm.seed,
                "weapons": list(self.weapons), "features": list(FEATURES)}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict) -> NextWaypoint:
        """The saved models; bc's coefficients only mean anything in the order they were
        fitted on, so an artifact of other :data:`FEATURES` is refused."""
        if list(meta.get("features", ())) != list(FEATURES):
            raise ValueError(f"next_waypoint: the artifact's features {meta.get('features')} are not "
                             f"this code's {list(FEATURES)}; refit the model stage")
        order = int(meta["ppm_order"])
        ppm = VariableOrderMarkov(max_order=order, seed=int(meta.get("ppm_seed", 0)))
        if f"{PREFIX}hw1_keys" in arrays:  # the count tables (model 8 on)
            ppm.moves_ = pl.DataFrame(schema={**{c: pl.Int64 for c in (*history(order), "dst")},
                                              "group": pl.String})  # not saved: its counts are
            ppm._counts_cache = (ppm.moves_, _counts_from_arrays(arrays, order))
        else:  # model 7 saved every training move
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
        spots = arrays.get(f"{PREFIX}spots")  # format 3 on; before: the nearest spot alone
        return cls(ppm, bc, arrays[f"{PREFIX}xyz"], arrays[f"{PREFIX}kinds"], list(meta["weapons"]),
                   arrays[f"{PREFIX}weapon_dist"], rest,
                   None if spots is None else spots.astype(np.int64))
