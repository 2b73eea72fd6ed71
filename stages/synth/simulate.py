"""The match simulation of the synthetic corpus: players, items and fights, frame by frame.

Plain Python over 2-3 :class:`~stages.synth.players.Player` objects per
100 ms frame (cheap at this size); the result is a :class:`Log` of per-frame,
per-client columns plus event lists that :mod:`stages.synth.corpus` turns into
frame models. :func:`simulate` plays a deathmatch of a fixed length;
:func:`simulate_task` has one player perform a pickup task again and again, from
a new spawn point each time, and lasts as long as that takes.
"""

from __future__ import annotations

import math

import numpy as np

from stages.learn.angles import wrap180

from .items import ITEM_KINDS, WEAPONS
from .level import ITEM_SPOTS, SPAWNS, NavGraph, room_of
from .players import PICKUP_REACH, SIGHT, Player

CHAN_VOICE, CHAN_ITEM = 2, 3

_NAV: NavGraph | None = None
_DIST: dict = {}  # walking distance from a start point to every item spot (map constant)
_SPOT_POS = np.asarray([s.pos for s in ITEM_SPOTS], float)


def _nav() -> NavGraph:
    global _NAV
    if _NAV is None:
        _NAV = NavGraph()
    return _NAV


class Log:
    """Per-frame record of every player plus the events of the match."""

    def __init__(self, n_frames: int, names: list[str]) -> None:
        self.names = names
        shape = (n_frames, len(names))
        z = lambda dtype=np.int32: np.zeros(shape, dtype)  # noqa: E731
        self.origin = np.zeros(shape + (3,))
        self.view = np.zeros(shape + (3,))
        self.alive, self.moving, self.teleported, self.landed = z(bool), z(bool), z(bool), z(bool)
        self.jumping = z(bool)
        self.health, self.armor, self.frags, self.ammo, self.delta_yaw = z(), z(), z(), z(), z()
        self.armor_kind = np.full(shape, "", object)
        self.weapon = np.full(shape, "Blaster", object)
        self.fire_t, self.hurt_t, self.bonus_t, self.pickup_t = z(), z(), z(), z()
        self.pickup_item = np.full(shape, "", object)
        self.pickup_icon = np.full(shape, "", object)
        self.spot_present = np.zeros((n_frames, len(ITEM_SPOTS)), bool)
        self.spot_respawned = np.zeros((n_frames, len(ITEM_SPOTS)), bool)
        self.pickups: list[tuple] = []
        self.kills: list[tuple] = []
        self.sounds: list[tuple[int, int, str, int]] = []  # frame, client, sound, channel
        self.flashes: list[tuple[int, int, int]] = []  # frame, client, MZ
        self.repeats: list[tuple[int, int, int, int]] = []  # task demos: start, end, repeat, spawn

    def truncate(self, n_frames: int) -> None:
        """Keep the first ``n_frames`` frames of every per-frame column."""
        for name, value in vars(self).items():
            if isinstance(value, np.ndarray):
                setattr(self, name, value[:n_frames])


class _Hud:
    """Per-client screen counters: frames since hurt, since the bonus flash, since a pickup."""

    def __init__(self, n: int) -> None:
        self.hurt, self.bonus, self.pick_t = np.full(n, 99), np.full(n, 99), np.full(n, 99)
        self.pick_item, self.pick_icon = [""] * n, [""] * n

    def tick(self) -> None:
        self.hurt += 1
        self.bonus += 1
        self.pick_t += 1


def simulate(rng: np.random.Generator, n_frames: int, names: list[str]) -> Log:
    nav, dist = _nav(), _DIST
    n = len(names)
    spawns = rng.permutation(len(SPAWNS))
    players = [Player(c, np.random.default_rng(rng.integers(2**63))) for c in range(n)]
    for p, s in zip(players, spawns):
        p.spawn(int(s))
    available = np.ones(len(ITEM_SPOTS), bool)
    respawn_at = np.full(len(ITEM_SPOTS), -1)
    log = Log(n_frames, names)
    hud = _Hud(n)
    for t in range(n_frames):
        due = (~available) & (respawn_at == t)
        available |= due
        log.spot_respawned[t] = due
        for p in players:
            if p.respawn_due():
                far = [min((np.linalg.norm(np.asarray(s[0]) - q.floor) for q in players if q is not p),
                           default=0.0) for s in SPAWNS]
                p.spawn(int(np.argmax(np.asarray(far) + rng.uniform(0, 400, len(SPAWNS)))))
        for p in players:
            p.step(nav, dist, available)
        _take_items(t, players, available, respawn_at, log, hud)
        _combat(rng, t, players, log, hud.hurt)
        log.spot_present[t] = available
        _record(t, players, log, hud)
        hud.tick()
    return log


def simulate_task(rng: np.random.Generator, name: str, task: list[int], repeats: int,
                  max_repeat_frames: int = 1200) -> Log:
    """One player, alone on the map, takes the item spots ``task`` in order ``repeats`` times.

    Each repeat starts as a new round would: every item is back (an item-respawn
    event for those taken), and the player respawns at the next spawn point of a
    seeded permutation (so consecutive repeats start apart and up to 5 repeats all
    differ) with a spawn's inventory: blaster, 100 health, no armor. A repeat ends at
    its last pickup (``log.repeats``: first frame, last-pickup frame, repeat, spawn);
    the player stands 1-2 s, then the next one starts. The log ends when the last
    repeat's stand is over, so its length is what the task took; a repeat longer
    than ``max_repeat_frames`` is an error (an infeasible task).
    """
    nav, dist = _nav(), _DIST
    order = rng.permutation(len(SPAWNS))
    p = Player(0, np.random.default_rng(rng.integers(2**63)))
    limit = repeats * max_repeat_frames
    available = np.ones(len(ITEM_SPOTS), bool)
    respawn_at = np.full(len(ITEM_SPOTS), -1)
    log = Log(limit, [name])
    hud = _Hud(1)
    repeat, start, next_at = -1, 0, 0
    for t in range(limit):
        due = (~available) & (respawn_at == t)
        if t == next_at:
            if repeat + 1 == repeats:
                log.truncate(t)
                return log
            repeat, start, next_at = repeat + 1, t, -1
            due = ~available  # a new round: every item is back
            spawn = int(order[repeat % len(order)])
            p.spawn(spawn)
            p.task = list(task)
            hud.pick_t[0] = hud.bonus[0] = hud.hurt[0] = 99  # respawning clears the screen
        elif t - start >= max_repeat_frames:
            raise RuntimeError(f"task {task} repeat {repeat} not done in {max_repeat_frames} frames")
        available |= due
        log.spot_respawned[t] = due
        respawn_at[due] = -1
        if t != start:  # the respawn frame shows the player at the spawn, teleported
            p.step(nav, dist, available)
        _take_items(t, [p], available, respawn_at, log, hud)
        if next_at < 0 and not p.task:
            log.repeats.append((start, t, repeat, spawn))
            next_at = t + int(rng.integers(10, 21))
        log.spot_present[t] = available
        _record(t, [p], log, hud)
        hud.tick()
    raise AssertionError("unreachable: the last repeat ends the log")


def _take_items(t: int, players: list[Player], available: np.ndarray, respawn_at: np.ndarray,
                log: Log, hud: _Hud) -> None:
    """Pickups: whoever reaches an available item takes it (a task performer ticks it off)."""
    for p in players:
        if not p.alive:
            continue
        d = _SPOT_POS - p.floor
        near = available & (np.hypot(d[:, 0], d[:, 1]) < PICKUP_REACH) & (np.abs(d[:, 2]) < 48)
        for s in np.flatnonzero(near):
            if p.pick_up(s):
                kind = ITEM_KINDS[ITEM_SPOTS[s].item]
                available[s], respawn_at[s] = False, t + kind.respawn
                log.pickups.append((t, p.client, kind.item, ITEM_SPOTS[s].item, s, *p.origin))
                log.sounds.append((t, p.client, kind.sound, CHAN_ITEM))
                hud.pick_t[p.client], hud.bonus[p.client] = 0, 0
                hud.pick_item[p.client], hud.pick_icon[p.client] = kind.item, kind.icon
                if p.task and p.task[0] == s:
                    p.task.pop(0)


def _record(t: int, players: list[Player], log: Log, hud: _Hud) -> None:
    """Frame ``t`` of every player's columns."""
    for p in players:
        c = p.client
        log.origin[t, c], log.view[t, c] = p.origin, (p.pitch, p.yaw, p.roll)
        log.alive[t, c], log.moving[t, c] = p.alive, p.route is not None
        log.teleported[t, c], log.landed[t, c] = p.teleported, p.just_landed
        log.jumping[t, c] = p.jump_t >= 0
        log.health[t, c], log.armor[t, c], log.frags[t, c] = p.health, p.armor, p.frags
        log.armor_kind[t, c] = p.armor_kind or ""
        log.weapon[t, c] = p.weapon
        w = WEAPONS[p.weapon]
        log.ammo[t, c] = p.ammo[w.ammo] if w.ammo else 0
        log.delta_yaw[t, c] = p.delta_yaw
        log.fire_t[t, c], log.hurt_t[t, c], log.bonus_t[t, c] = p.fire_t, hud.hurt[c], hud.bonus[c]
        log.pickup_t[t, c] = hud.pick_t[c]
        log.pickup_item[t, c], log.pickup_icon[t, c] = hud.pick_item[c], hud.pick_icon[c]


def _in_sight(p: Player, q: Player) -> bool:
    """Crude line of sight: the same room, or close by on the same level (walls elsewhere)."""
    d = math.dist(q.origin, p.origin)
    if d > SIGHT or abs(q.origin[2] - p.origin[2]) > 80:
        return False
    rp = room_of(p.floor)
    return (rp >= 0 and rp == room_of(q.floor)) or d < 320


def _combat(rng, t: int, players: list[Player], log: Log, hurt: np.ndarray) -> None:
    """Engage, aim and fire; apply hits, deaths, frags and obituaries."""
    for p in players:
        if not p.alive:
            continue
        seen = [q for q in players if q is not p and q.alive and _in_sight(p, q)]
        if p.enemy is not None and (p.enemy not in seen or rng.random() < 0.08):
            p.enemy = None
        if p.enemy is None and seen and rng.random() < 0.3 * p.aggression:
            p.enemy = min(seen, key=lambda q: math.dist(q.origin, p.origin))
        q = p.enemy
        if q is None or p.refire > 0:
            continue
        d = q.origin - p.origin
        if abs(wrap180(math.degrees(math.atan2(d[1], d[0])) - p.yaw)) > 12:
            continue
        w = WEAPONS[p.weapon]
        if w.ammo:
            p.ammo[w.ammo] -= 1
        p.refire, p.fire_t = w.refire, 0
        log.flashes.append((t, p.client, w.flash))
        dist = float(np.linalg.norm(d))
        if rng.random() < w.accuracy * max(0.1, 1.0 - dist / 1200.0):
            damage, obit, means = w.damage, w.obituary, w.means
            if w.item == "Rocket Launcher" and rng.random() < 0.6:
                damage, obit, means = 50, ("almost dodged", "'s rocket"), "r_splash"
            elif w.item == "Super Shotgun":
                damage = max(10, int(damage * (1.0 - dist / 1000.0)))
            q.take_damage(damage)
            hurt[q.client] = 0
            log.sounds.append((t, q.client, "player/male/pain50_1.wav", CHAN_VOICE))
            if q.health <= 0:
                q.die(p)
                p.frags += 1
                p.enemy = None
                text = f"{log.names[q.client]} {obit[0]} {log.names[p.client]}{obit[1]}\n"
                log.kills.append((t, p.client, q.client, means, text))
                log.sounds.append((t, q.client, "player/male/death1.wav", CHAN_VOICE))
        if w.ammo and p.ammo[w.ammo] <= 0:
            p.weapon = p.best_weapon()
