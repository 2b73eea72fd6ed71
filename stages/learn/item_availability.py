"""Which item spots a player knows are empty: its own pickups within the item's respawn time.

A player that just took the armor shard it stands on does not walk to "the nearest
armor": that spot is empty for the next 20 s, and it knows so because it emptied it.
``bc``'s situation features (:mod:`.next_waypoint`) therefore measure the walk to the
nearest spot of a kind *that the player has not itself emptied within the item's
respawn time*. Pickups by other players are not counted: a player need not have seen
them.

Respawn times are baseq2's deathmatch ones (``g_items.c``, ``SetRespawn``): armor 20 s
(``Pickup_Armor``), health, ammo and weapons 30 s (``Pickup_Health`` without
``HEALTH_TIMED``, ``Pickup_Ammo``, ``Pickup_Weapon`` without weapons stay), powerups
and packs their item's ``quantity`` (Quad, Adrenaline, Bandolier, ... 60 s,
Invulnerability 300 s, Ammo Pack 180 s). Mega Health respawns 20 s after its bonus has
worn off, so 30 s is a floor for it.

Columnar: per kind the :data:`NEAREST` nearest spots of every waypoint (their walking
distances and waypoint ids, (4, K, n)); per step the player's :data:`MAX_TAKEN` most
recent own pickups still empty (spot waypoint and kind, (rows, M)). The walk to the
nearest available spot is then one comparison of the two and a masked minimum.
"""

from __future__ import annotations

import numpy as np

from .inventory import ARMOR_PICKUPS, HEALTH_PICKUPS, WEAPONS

KINDS = ("health", "armor", "ammo", "any")
#: kind index of a taken item: the three of KINDS, and a weapon (which counts for "any" only)
TAKEN_KINDS = ("health", "armor", "ammo", "weapon")
NEAREST = 3  # spots kept per kind and waypoint
MAX_TAKEN = 4  # own pickups per step that can empty a spot
RESPAWN_S = {"health": 30.0, "armor": 20.0, "ammo": 30.0, "weapon": 30.0}
RESPAWN_ITEM_S = {"Quad Damage": 60.0, "Invulnerability": 300.0, "Silencer": 60.0,
                  "Rebreather": 60.0, "Environment Suit": 60.0, "Adrenaline": 60.0,
                  "Bandolier": 60.0, "Ammo Pack": 180.0, "Ancient Head": 60.0,
                  "Power Screen": 60.0, "Power Shield": 60.0}


def kind_of(item: str) -> str:
    """The kind of a baseq2 pickup name: health, armor, weapon or ammo (everything else)."""
    if item in HEALTH_PICKUPS:
        return "health"
    if item in ARMOR_PICKUPS:
        return "armor"
    return "weapon" if item in WEAPONS else "ammo"


def respawn_s(item: str) -> float:
    """Seconds the spot of ``item`` stays empty after a deathmatch pickup (module docstring)."""
    return RESPAWN_ITEM_S.get(item, RESPAWN_S[kind_of(item)])


def nearest_spots(dist: np.ndarray, nodes: np.ndarray, rows_of_kind: list[np.ndarray], far: float,
                  k: int = NEAREST) -> tuple[np.ndarray, np.ndarray]:
    """Per kind the ``k`` nearest spots of every waypoint: walking distances (4, k, n; ``far``
    past the last spot) and the spots' waypoints (4, k, n; -1 there), from ``dist``
    (spot waypoints ``nodes`` x waypoints, finite) and each kind's rows of it."""
    n = dist.shape[1]
    d_out, s_out = np.full((len(rows_of_kind), k, n), far), np.full((len(rows_of_kind), k, n), -1, np.int64)
    for i, rows in enumerate(rows_of_kind):
        if not len(rows):
            continue
        sub = dist[rows]
        order = np.argsort(sub, axis=0, kind="stable")[:k]
        d_out[i, :len(order)] = np.take_along_axis(sub, order, 0)
        s_out[i, :len(order)] = nodes[rows][order]
    return d_out, s_out


def available_walk(kinds: np.ndarray, spots: np.ndarray, i: int, at: np.ndarray,
                   taken: np.ndarray | None, taken_kind: np.ndarray | None) -> np.ndarray:
    """(rows,) walk from waypoint ``at`` to the nearest spot of kind ``KINDS[i]`` that the
    row's player has not emptied (``taken``: spot waypoints, -1 none, ``taken_kind``: their
    :data:`TAKEN_KINDS` index, (rows, M)); ``kinds``/``spots`` of :func:`nearest_spots`.
    Every kept spot emptied: the farthest distance known (no spot of the kind in reach)."""
    d = kinds[i][:, at].T  # (rows, K)
    if taken is None or not taken.shape[1] or d.shape[1] == 1 and spots[i].max(initial=-1) < 0:
        return d[:, 0]
    ids = spots[i][:, at].T
    mine = (taken_kind == i) | ((i == KINDS.index("any")) & (taken_kind >= 0))
    tk = np.where(mine & (taken >= 0), taken, -2)
    gone = (ids[:, :, None] == tk[:, None, :]).any(2)
    return np.where(gone, kinds[i].max(initial=1.0), d).min(1)


def taken_of_status(pickups, spots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(M,) spot waypoints and kinds a bot's ``pickups`` (``(item, spot waypoint, seconds
    ago)``, any order) leave empty: those within the item's respawn time, most recent first,
    at most :data:`MAX_TAKEN`; a waypoint that is no kept spot (``spots``) is ignored."""
    known = set(np.unique(spots[spots >= 0]).tolist())
    live = sorted((float(age), int(node), TAKEN_KINDS.index(kind_of(item)))
                  for item, node, age in (pickups or ()) if 0 <= float(age) < respawn_s(item)
                  and int(node) in known)[:MAX_TAKEN]
    node = np.full(MAX_TAKEN, -1, np.int64)
    kind = np.full(MAX_TAKEN, -1, np.int64)
    for j, (_age, w, k) in enumerate(live):
        node[j], kind[j] = w, k
    return node, kind
