"""Synthetic corpus: scripted deathmatches on ``synth1`` written as protocol-34 .dm2 files.

:func:`synth_frames` simulates one demo (2-3 players, one of them recording)
and returns the ground truth: the :class:`~stages.demo.framemodel.DemoModel`
the file is written from, plus what happened (pickups, kills, every player's
true track). :func:`write_corpus` writes N such demos, all on the one map, for
``make all`` without a CORPUS; :func:`bench_corpus` writes the 1,000-demo
corpus of the scale benchmark. Everything is deterministic in the seed.

Example
-------
>>> from stages.demo.synth import synth_frames
>>> demo = synth_frames(seed=1, frames=50, players=2)
>>> demo.model.n_frames, demo.model.playernum
(50, 0)
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from .framemodel import ANGLE8, ANGLE16, COORD, DemoModel, EntityTrack, Message, MuzzleFlash, \
    PlayerTrack, Print, Sound
from .protocol import (
    CS_ITEMS,
    PRINT_MEDIUM,
    STAT_AMMO,
    STAT_AMMO_ICON,
    STAT_ARMOR,
    STAT_ARMOR_ICON,
    STAT_FRAGS,
    STAT_HEALTH,
    STAT_HEALTH_ICON,
    STAT_LAYOUTS,
    STAT_PICKUP_ICON,
    STAT_PICKUP_STRING,
    STAT_SELECTED_ICON,
    STAT_SELECTED_ITEM,
)
from .synthitems import ITEM_INDEX, ITEM_KINDS, NAMES, SKINS, WEAPONS, configstrings, \
    image_index, model_index, sound_index
from .synthmap import ITEM_SPOTS, MAP_NAME, MAP_TITLE, SPAWNS, NavGraph, room_of
from .synthplay import PICKUP_REACH, PVS_RANGE, SIGHT, Player
from .writer import write_dm2

ITEM_ENTITY_BASE = 20  # entity numbers of item spots (after clients and body queue)
PICKUP_SHOW = 30  # frames the pickup icon/string stay in the stats (3 s)
EV_ITEM_RESPAWN, EV_FOOTSTEP, EV_FALLSHORT, EV_PLAYER_TELEPORT = 1, 2, 3, 6
PMF_ON_GROUND, PMF_TIME_LAND, PMF_TIME_TELEPORT = 4, 16, 32
PM_NORMAL, PM_DEAD = 0, 2
SOLID_ALIVE = 2 | (3 << 5) | (8 << 10)  # packed bbox +-16, -24..+32
SOLID_DEAD = 2 | (3 << 5) | (3 << 10)  # -24..-8
CHAN_VOICE, CHAN_ITEM = 2, 3
ATTN_NORM = 64

_NAV: NavGraph | None = None
_DIST: dict = {}  # walking distance from a start point to every item spot (map constant)
_SPOT_POS = np.asarray([s.pos for s in ITEM_SPOTS], float)


def _nav() -> NavGraph:
    global _NAV
    if _NAV is None:
        _NAV = NavGraph()
    return _NAV


@dataclass
class SynthDemo:
    """Ground truth of one synthetic demo.

    ``origins``/``alive``/``health``/``armor`` are per frame and client
    (frames x players) before quantization; ``pickups`` and ``kills`` list
    what happened (``frame_index`` into the model's frames).
    """

    model: DemoModel
    names: list[str]
    origins: np.ndarray
    alive: np.ndarray
    health: np.ndarray
    armor: np.ndarray
    pickups: pa.Table
    kills: pa.Table

    @property
    def pov(self) -> int:
        return self.model.playernum


class _Log:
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


def _simulate(rng: np.random.Generator, n_frames: int, names: list[str]) -> _Log:
    nav, dist = _nav(), _DIST
    n = len(names)
    spawns = rng.permutation(len(SPAWNS))
    players = [Player(c, np.random.default_rng(rng.integers(2**63))) for c in range(n)]
    for p, s in zip(players, spawns):
        p.spawn(int(s))
    available = np.ones(len(ITEM_SPOTS), bool)
    respawn_at = np.full(len(ITEM_SPOTS), -1)
    log = _Log(n_frames, names)
    hurt = np.full(n, 99)
    bonus = np.full(n, 99)
    pick_t = np.full(n, 99)
    pick_item, pick_icon = [""] * n, [""] * n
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
        for p in players:  # pickups: whoever reaches an available item takes it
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
                    pick_t[p.client], bonus[p.client] = 0, 0
                    pick_item[p.client], pick_icon[p.client] = kind.item, kind.icon
        _combat(rng, t, players, log, hurt)
        log.spot_present[t] = available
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
            log.fire_t[t, c], log.hurt_t[t, c], log.bonus_t[t, c] = p.fire_t, hurt[c], bonus[c]
            log.pickup_t[t, c] = pick_t[c]
            log.pickup_item[t, c], log.pickup_icon[t, c] = pick_item[c], pick_icon[c]
        hurt += 1
        bonus += 1
        pick_t += 1
    return log


def _in_sight(p: Player, q: Player) -> bool:
    """Crude line of sight: the same room, or close by on the same level (walls elsewhere)."""
    d = math.dist(q.origin, p.origin)
    if d > SIGHT or abs(q.origin[2] - p.origin[2]) > 80:
        return False
    rp = room_of(p.floor)
    return (rp >= 0 and rp == room_of(q.floor)) or d < 320


def _combat(rng, t: int, players: list[Player], log: _Log, hurt: np.ndarray) -> None:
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
        if abs(((math.degrees(math.atan2(d[1], d[0])) - p.yaw) + 180) % 360 - 180) > 12:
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


# --------------------------------------------------------------------------
# Simulation log -> frame model (all columns at once)
# --------------------------------------------------------------------------


def _coord(x: np.ndarray) -> np.ndarray:
    return np.round(x * COORD).astype(np.int16)


def _angle16(deg: np.ndarray) -> np.ndarray:
    return ((np.round(deg * ANGLE16).astype(np.int64) + 32768) % 65536 - 32768).astype(np.int16)


def _angle8(deg: np.ndarray) -> np.ndarray:
    return (np.round(deg * ANGLE8).astype(np.int64) % 256).astype(np.uint8)


def _lookup(values: np.ndarray, table: dict, default=0) -> np.ndarray:
    """Map an object column through ``table`` (few distinct values: unique + inverse)."""
    uniq, inv = np.unique(values.astype(str), return_inverse=True)
    return np.array([table.get(u, default) for u in uniq], np.int64)[inv]


_WEAPON_VIEW = {w: model_index(v.view_model) for w, v in WEAPONS.items()}
_WEAPON_ICON = {w: image_index(v.icon) for w, v in WEAPONS.items()}
_WEAPON_AMMO_ICON = {w: image_index(ITEM_KINDS[v.ammo].icon) for w, v in WEAPONS.items() if v.ammo}
_ARMOR_ICON = {k: image_index(ITEM_KINDS[k].icon) for k in ("Jacket Armor", "Combat Armor", "Body Armor")}


def _player_track(log: _Log, c: int) -> PlayerTrack:
    n = log.origin.shape[0]
    t = np.arange(n)
    pt = PlayerTrack.zeros(n)
    alive = log.alive[:, c]
    pt.origin[:] = _coord(log.origin[:, c])
    vel = np.zeros((n, 3))
    vel[1:] = np.diff(log.origin[:, c], axis=0) / 0.1
    vel[log.teleported[:, c] | ~alive] = 0.0
    pt.velocity[:] = np.clip(np.round(vel * COORD), -32768, 32767)
    pt.pm_type[:] = np.where(alive, PM_NORMAL, PM_DEAD)
    pt.pm_flags[:] = (np.where(log.jumping[:, c], 0, PMF_ON_GROUND)
                      | np.where(log.teleported[:, c], PMF_TIME_TELEPORT, 0)
                      | np.where(log.landed[:, c], PMF_TIME_LAND, 0))
    pt.pm_time[:] = np.where(log.teleported[:, c], 14, np.where(log.landed[:, c], 8, 0))
    pt.gravity[:] = 800
    pt.delta_angles[:, 1] = log.delta_yaw[:, c]
    pt.viewoffset[:, 2] = np.where(alive, 22 * 4, -8 * 4)
    pt.viewangles[:] = _angle16(log.view[:, c])
    hurt, bonus, fire = log.hurt_t[:, c], log.bonus_t[:, c], log.fire_t[:, c]
    pt.kick_angles[:, 0] = np.where(hurt == 0, -8, np.where(hurt == 1, -4, 0))
    weapon = log.weapon[:, c]
    pt.gunindex[:] = np.where(alive, _lookup(weapon, _WEAPON_VIEW), 0)
    pt.gunframe[:] = np.where(alive, np.where(fire < 5, 5 + fire, 30 + t % 20), 0)
    red, gold = hurt < 5, (hurt >= 5) & (bonus < 3)
    pt.blend[:] = np.where(red[:, None], np.stack([np.full(n, 255), 0 * t, 0 * t,
                                                    np.clip((0.5 - 0.1 * hurt) * 255, 0, 255)], 1),
                           np.where(gold[:, None], np.stack([np.full(n, 217), np.full(n, 178),
                                                             np.full(n, 76), np.clip(
                                                                 (0.25 - 0.1 * bonus) * 255, 0, 255)], 1), 0))
    pt.fov[:] = 90
    st = pt.stats
    st[:, STAT_HEALTH_ICON] = image_index("i_health")
    st[:, STAT_HEALTH] = log.health[:, c]
    st[:, STAT_AMMO_ICON] = _lookup(weapon, _WEAPON_AMMO_ICON)
    st[:, STAT_AMMO] = log.ammo[:, c]
    armor = log.armor[:, c]
    st[:, STAT_ARMOR_ICON] = np.where(armor > 0, _lookup(log.armor_kind[:, c], _ARMOR_ICON), 0)
    st[:, STAT_ARMOR] = armor
    st[:, STAT_SELECTED_ICON] = _lookup(weapon, _WEAPON_ICON)
    showing = log.pickup_t[:, c] < PICKUP_SHOW
    st[:, STAT_PICKUP_ICON] = np.where(showing, _lookup(log.pickup_icon[:, c],
                                                        {k.icon: image_index(k.icon) for k in ITEM_KINDS.values()}), 0)
    st[:, STAT_PICKUP_STRING] = np.where(showing, CS_ITEMS + _lookup(log.pickup_item[:, c], ITEM_INDEX), 0)
    st[:, STAT_SELECTED_ITEM] = _lookup(weapon, ITEM_INDEX)
    st[:, STAT_LAYOUTS] = np.where(alive, 0, 1)
    st[:, STAT_FRAGS] = log.frags[:, c]
    return pt


def _visible(log: _Log, pov: int) -> np.ndarray:
    """(F, P) which clients the recording player's client is sent (a crude PVS: distance)."""
    d = np.linalg.norm(log.origin - log.origin[:, pov:pov + 1], axis=2)
    vis = d < PVS_RANGE
    vis[:, pov] = True
    return vis


def _entity_track(log: _Log, pov: int) -> tuple[EntityTrack, EntityTrack]:
    n, n_players = log.alive.shape
    spots = len(ITEM_SPOTS)
    numbers = np.r_[np.arange(1, n_players + 1), ITEM_ENTITY_BASE + np.arange(spots)]
    ents = EntityTrack.zeros(n, numbers)
    t = np.arange(n)[:, None]
    cl = np.arange(n_players)[None, :]
    alive = log.alive
    last_alive = np.maximum.accumulate(np.where(alive, t, -1), axis=0)
    dead_for = t - last_alive
    p = slice(0, n_players)
    ents.present[:, p] = _visible(log, pov)
    ents.modelindex[:, p] = 255
    ents.modelindex2[:, p] = np.where(alive, 255, 0)
    ents.skin[:, p] = cl
    ents.frame[:, p] = np.where(~alive, 178 + np.minimum(dead_for - 1, 5),
                                np.where(log.jumping, 67, np.where(log.moving, 40 + (t + cl) % 6,
                                                                   (t + cl) % 40)))
    ents.origin[:, p] = _coord(log.origin)
    ents.angles[:, p, 0] = _angle8(log.view[:, :, 0] / 3.0)
    ents.angles[:, p, 1] = _angle8(log.view[:, :, 1])
    step = alive & log.moving & ~log.jumping & ((t + cl) % 3 == 0)
    ents.event[:, p] = np.where(log.teleported, EV_PLAYER_TELEPORT,
                                np.where(log.landed, EV_FALLSHORT, np.where(step, EV_FOOTSTEP, 0)))
    ents.solid[:, p] = np.where(alive, SOLID_ALIVE, SOLID_DEAD)
    i = slice(n_players, None)
    ents.present[:, i] = log.spot_present
    ents.modelindex[:, i] = [model_index(ITEM_KINDS[s.item].model) for s in ITEM_SPOTS]
    ents.effects[:, i] = 1  # EF_ROTATE
    ents.renderfx[:, i] = 512  # RF_GLOW
    ents.origin[:, i] = _coord(np.asarray([s.pos for s in ITEM_SPOTS], float) + (0, 0, 16))
    ents.event[:, i] = np.where(log.spot_respawned, EV_ITEM_RESPAWN, 0)
    base = EntityTrack.zeros(1, numbers)
    for name in ("modelindex", "effects", "renderfx", "origin"):
        getattr(base, name)[0, i] = getattr(ents, name)[0, i]
    base.present[0, i] = True
    return ents, base


def _messages(log: _Log, pov: int) -> tuple[dict, dict]:
    vis = _visible(log, pov)
    reliable: dict[int, list[Message]] = {}
    unreliable: dict[int, list[Message]] = {}
    for t, _attacker, _target, _means, text in log.kills:
        reliable.setdefault(t, []).append(Print(text, PRINT_MEDIUM))
    for t, c, sound, chan in log.sounds:
        if vis[t, c]:
            unreliable.setdefault(t, []).append(
                Sound(sound_index(sound), entity=c + 1, channel=chan,
                      origin=tuple(int(v) for v in _coord(log.origin[t, c]))))
    for t, c, flash in log.flashes:
        if vis[t, c]:
            unreliable.setdefault(t, []).append(MuzzleFlash(c + 1, flash))
    return reliable, unreliable


def _delta_frames(rng: np.random.Generator, serverframes: np.ndarray) -> np.ndarray:
    """Previous frame mostly; now and then 2-4 back (lost acks) or none (full update)."""
    n = len(serverframes)
    back = np.where(rng.random(n) < 0.04, rng.integers(2, 5, n), 1)
    idx = np.arange(n) - back
    df = np.where(idx >= 0, serverframes[np.maximum(idx, 0)], -1)
    df[rng.random(n) < 0.004] = -1
    df[0] = -1
    return df


def synth_frames(seed: int | tuple[int, ...] = 0, frames: int = 1500, players: int = 3,
                 pov: int = 0, drop_rate: float = 0.0) -> SynthDemo:
    """Simulate one demo of ``frames`` server frames seen by client ``pov``.

    ``drop_rate`` drops that share of frames from the file (never the first)
    while later frames may still delta from them, as on a lossy link; the
    reader must mark those later frames invalid. 0 gives a clean demo.
    """
    if not 1 <= players <= len(NAMES) or not 0 <= pov < players:
        raise ValueError("need 1..8 players and 0 <= pov < players")
    rng = np.random.default_rng(list(np.atleast_1d(seed)))
    order = rng.permutation(len(NAMES))[:players]
    names, skins = [NAMES[k] for k in order], [SKINS[k] for k in order]
    log = _simulate(rng, frames, names)
    serverframes = (int(rng.integers(50, 5000)) + np.arange(frames)).astype(np.int32)
    deltaframes = _delta_frames(rng, serverframes).astype(np.int32)
    dropped = rng.random(frames) < drop_rate
    dropped[0] = False
    ents, base = _entity_track(log, pov)
    reliable, unreliable = _messages(log, pov)
    model = DemoModel(playernum=pov, serverframes=serverframes, deltaframes=deltaframes,
                      player=_player_track(log, pov), entities=ents, baselines=base,
                      configstrings=configstrings(names, skins), levelname=MAP_TITLE,
                      servercount=int(rng.integers(1, 2**31)), dropped=dropped,
                      reliable=reliable, unreliable=unreliable)
    pk = list(zip(*log.pickups)) if log.pickups else [[]] * 8
    kl = list(zip(*log.kills)) if log.kills else [[]] * 5
    pickups = pa.table({
        "frame_index": pa.array(pk[0], pa.int32()), "serverframe": pa.array(
            serverframes[list(pk[0])] if pk[0] else [], pa.int32()),
        "client": pa.array(pk[1], pa.int16()), "item": pa.array(pk[2], pa.string()),
        "spot_item": pa.array(pk[3], pa.string()), "spot": pa.array(pk[4], pa.int16()),
        "x": pa.array(pk[5], pa.float32()), "y": pa.array(pk[6], pa.float32()),
        "z": pa.array(pk[7], pa.float32())})
    kills = pa.table({
        "frame_index": pa.array(kl[0], pa.int32()), "serverframe": pa.array(
            serverframes[list(kl[0])] if kl[0] else [], pa.int32()),
        "attacker": pa.array(kl[1], pa.int16()), "target": pa.array(kl[2], pa.int16()),
        "means": pa.array(kl[3], pa.string()), "text": pa.array(kl[4], pa.string())})
    return SynthDemo(model=model, names=names, origins=log.origin, alive=log.alive,
                     health=log.health, armor=log.armor, pickups=pickups, kills=kills)


# --------------------------------------------------------------------------
# Corpora
# --------------------------------------------------------------------------


def demo_path(out_dir: Path, seed: int, i: int) -> Path:
    return Path(out_dir) / f"{MAP_NAME}-s{seed}-{i:04d}.dm2"


def _write_one(job: tuple[str, int, int, int, int | None]) -> str:
    out_dir, seed, i, frames, players = job
    n_players = players or 2 + i % 2
    demo = synth_frames(seed=(seed, i), frames=frames, players=n_players, pov=i % n_players)
    return str(write_dm2(demo.model, demo_path(Path(out_dir), seed, i)))


def _jobs(out_dir, demos, seed, frames, players) -> Iterator[tuple]:
    return ((str(out_dir), seed, i, frames, players) for i in range(demos))


def write_corpus(out_dir: str | Path, demos: int = 6, seed: int = 0, frames: int = 1500,
                 players: int | None = None, workers: int = 1) -> list[Path]:
    """Write ``demos`` synthetic .dm2 files on ``synth1`` into ``out_dir``; returns their paths.

    Demo ``i`` has 2 or 3 players (alternating, unless ``players`` is given),
    is recorded by client ``i % players`` and is seeded by ``(seed, i)``, so
    any one demo can be regenerated alone. ``workers > 1`` writes in parallel.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = list(_jobs(out_dir, demos, seed, frames, players))
    if workers > 1 and demos > 1:
        with ProcessPoolExecutor(workers) as pool:
            return [Path(p) for p in pool.map(_write_one, jobs, chunksize=max(1, demos // (8 * workers)))]
    return [Path(_write_one(j)) for j in jobs]


def bench_corpus(out_dir: str | Path, demos: int = 1000, seed: int = 0, frames: int = 300,
                 workers: int = 1) -> list[Path]:
    """The scale-benchmark corpus: many short (30 s) demos, same map and generator."""
    return write_corpus(out_dir, demos=demos, seed=seed, frames=frames, workers=workers)
