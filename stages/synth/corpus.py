"""Synthetic corpus: scripted deathmatches on ``synth1`` written as protocol-34 .dm2 files.

:func:`synth_frames` simulates one demo (2-3 players, one of them recording)
and returns the ground truth: the :class:`~stages.synth.demo_model.DemoModel`
the file is written from, plus what happened (pickups, kills, every player's
true track). :func:`synth_mvd` gives the same kind of match as a server
recording (.mvd2: every player). :func:`synth_task` records one player
performing a pickup task (:mod:`stages.synth.tasks`) several times, as the
2004 paper's task demonstrations. :func:`write_corpus` writes N such demos,
all on the one map, for ``make all`` without a CORPUS, and task demos when
asked; :func:`bench_corpus` writes the 1,000-demo corpus of the scale
benchmark. Everything is deterministic in the seed.

Example
-------
>>> from stages.synth.corpus import synth_frames
>>> demo = synth_frames(seed=1, frames=50, players=2)
>>> demo.model.n_frames, demo.model.playernum
(50, 0)
"""

from __future__ import annotations

import gzip
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from stages.demo.protocol import (
    CS_ITEMS,
    PM_DEAD,
    PM_NORMAL,
    PMF_ON_GROUND,
    PMF_TIME_LAND,
    PMF_TIME_TELEPORT,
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

from .demo_model import ANGLE8, ANGLE16, COORD, DemoModel, EntityTrack, Message, MuzzleFlash, \
    PlayerTrack, Print, Sound
from .items import ITEM_INDEX, ITEM_KINDS, NAMES, SKINS, WEAPONS, configstrings, \
    image_index, model_index, sound_index
from .level import ITEM_SPOTS, MAP_NAME, MAP_TITLE
from .players import PVS_RANGE
from .simulate import Log, simulate, simulate_task
from .tasks import TASK_PRINT_LEVEL, draw_tasks, format_task_line, task_items
from .mvd2_writer import MvdModel, encode_mvd2
from .dm2_writer import encode_dm2

ITEM_ENTITY_BASE = 20  # entity numbers of item spots (after clients and body queue)
PICKUP_SHOW = 30  # frames the pickup icon/string stay in the stats (3 s)
# game-side values (q_shared.h) that the protocol carries as plain numbers
EV_ITEM_RESPAWN, EV_FOOTSTEP, EV_FALLSHORT, EV_PLAYER_TELEPORT = 1, 2, 3, 6
SOLID_ALIVE = 2 | (3 << 5) | (8 << 10)  # packed bbox +-16, -24..+32
SOLID_DEAD = 2 | (3 << 5) | (3 << 10)  # -24..-8
TASK_SEED = 0x7A5C  # third seed word of task demos (match demos are seeded by (seed, i))


@dataclass
class SynthDemo:
    """Ground truth of one synthetic demo.

    ``origins``/``alive``/``health``/``armor`` are per frame and client
    (frames x players) before quantization; ``pickups`` and ``kills`` list
    what happened (``frame_index`` into the model's frames). Task demos also
    have ``repeats``: one row per repeat (its first frame, the frame of its
    last pickup, the spawn it started from and the task line printed).
    """

    model: DemoModel
    names: list[str]
    origins: np.ndarray
    alive: np.ndarray
    health: np.ndarray
    armor: np.ndarray
    pickups: pa.Table
    kills: pa.Table
    repeats: pa.Table | None = None

    @property
    def pov(self) -> int:
        return self.model.playernum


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


def _player_track(log: Log, c: int) -> PlayerTrack:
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


def _visible(log: Log, pov: int | None) -> np.ndarray:
    """(F, P) which clients the recording player's client is sent (a crude PVS: distance).

    ``pov=None`` is the server's (MVD) view: everyone, always.
    """
    if pov is None:
        return np.ones(log.alive.shape, bool)
    d = np.linalg.norm(log.origin - log.origin[:, pov:pov + 1], axis=2)
    vis = d < PVS_RANGE
    vis[:, pov] = True
    return vis


def _entity_track(log: Log, pov: int | None) -> tuple[EntityTrack, EntityTrack]:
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


def _messages(log: Log, pov: int | None) -> tuple[dict, dict]:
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
    log = simulate(rng, frames, names)
    return _client_demo(rng, log, names, skins, pov, drop_rate)


def _client_demo(rng: np.random.Generator, log: Log, names: list[str], skins: list[str], pov: int,
                 drop_rate: float = 0.0, prints: dict | None = None) -> SynthDemo:
    """``log`` as client ``pov`` records it; ``prints``: extra reliable messages per frame."""
    frames = log.origin.shape[0]
    serverframes = (int(rng.integers(50, 5000)) + np.arange(frames)).astype(np.int32)
    deltaframes = _delta_frames(rng, serverframes).astype(np.int32)
    dropped = rng.random(frames) < drop_rate
    dropped[0] = False
    ents, base = _entity_track(log, pov)
    reliable, unreliable = _messages(log, pov)
    for t, msgs in (prints or {}).items():
        reliable.setdefault(t, []).extend(msgs)
    model = DemoModel(playernum=pov, serverframes=serverframes, deltaframes=deltaframes,
                      player=_player_track(log, pov), entities=ents, baselines=base,
                      configstrings=configstrings(names, skins), levelname=MAP_TITLE,
                      servercount=int(rng.integers(1, 2**31)), dropped=dropped,
                      reliable=reliable, unreliable=unreliable)
    return SynthDemo(model=model, names=names, origins=log.origin, alive=log.alive,
                     health=log.health, armor=log.armor, pickups=_pickups(log, serverframes),
                     kills=_kills(log, serverframes))


def _pickups(log: Log, serverframes: np.ndarray) -> pa.Table:
    cols = list(zip(*log.pickups)) if log.pickups else [()] * 8
    t = np.asarray(cols[0], np.int64)
    return pa.table({
        "frame_index": pa.array(t, pa.int32()), "serverframe": pa.array(serverframes[t], pa.int32()),
        "client": pa.array(cols[1], pa.int16()), "item": pa.array(cols[2], pa.string()),
        "spot_item": pa.array(cols[3], pa.string()), "spot": pa.array(cols[4], pa.int16()),
        "x": pa.array(cols[5], pa.float32()), "y": pa.array(cols[6], pa.float32()),
        "z": pa.array(cols[7], pa.float32())})


def _kills(log: Log, serverframes: np.ndarray) -> pa.Table:
    cols = list(zip(*log.kills)) if log.kills else [()] * 5
    t = np.asarray(cols[0], np.int64)
    return pa.table({
        "frame_index": pa.array(t, pa.int32()), "serverframe": pa.array(serverframes[t], pa.int32()),
        "attacker": pa.array(cols[1], pa.int16()), "target": pa.array(cols[2], pa.int16()),
        "means": pa.array(cols[3], pa.string()), "text": pa.array(cols[4], pa.string())})


def synth_mvd(seed: int | tuple[int, ...] = 0, frames: int = 1500, players: int = 3) -> SynthMvd:
    """Simulate one match and return it as a server recording (every player, every frame)."""
    if not 1 <= players <= len(NAMES):
        raise ValueError("need 1..8 players")
    rng = np.random.default_rng(list(np.atleast_1d(seed)))
    order = rng.permutation(len(NAMES))[:players]
    names, skins = [NAMES[k] for k in order], [SKINS[k] for k in order]
    log = simulate(rng, frames, names)
    return _server_demo(rng, log, names, skins)


def _server_demo(rng: np.random.Generator, log: Log, names: list[str], skins: list[str],
                 prints: dict | None = None) -> SynthMvd:
    """``log`` as the server records it (``prints`` as for :func:`_client_demo`)."""
    frames, players = log.alive.shape
    ents, _ = _entity_track(log, None)
    reliable, unreliable = _messages(log, None)
    for t, msgs in (prints or {}).items():
        reliable.setdefault(t, []).extend(msgs)
    cs = configstrings(names, skins)
    model = MvdModel(players=[_player_track(log, c) for c in range(players)],
                     ingame=np.ones((frames, players), bool), entities=ents, configstrings=cs,
                     servercount=int(rng.integers(1, 2**31)), dummy=-1,
                     reliable=reliable, unreliable=unreliable)
    return SynthMvd(model=model, names=names, origins=log.origin, alive=log.alive,
                    pickups=_pickups(log, np.arange(frames)), kills=_kills(log, np.arange(frames)))


@dataclass
class SynthMvd:
    """Ground truth of one synthetic .mvd2 (frame ``i`` of the file is simulation frame ``i``)."""

    model: MvdModel
    names: list[str]
    origins: np.ndarray
    alive: np.ndarray
    pickups: pa.Table
    kills: pa.Table


def synth_task(seed: int | tuple[int, ...], task_id: int, task: tuple[int, ...], repeats: int,
               fmt: str = "dm2") -> SynthDemo | SynthMvd:
    """One player performs ``task`` (item spots, :mod:`stages.synth.tasks`) ``repeats`` times.

    A single-player demo, as the paper's task demonstrations were: the performer
    records it (``fmt="dm2"``; ``"mvd2"`` gives the server's recording of the same
    run). Each repeat starts with a teleport to a new spawn point
    (``simulate.simulate_task``) and the task line
    ``format_task_line(task_id, repeat, spawn, items)`` printed at that frame.
    The demo is as long as the repeats take.
    """
    rng = np.random.default_rng(list(np.atleast_1d(seed)))
    k = int(rng.integers(len(NAMES)))
    names, skins = [NAMES[k]], [SKINS[k]]
    log = simulate_task(rng, names[0], list(task), repeats)
    items = task_items(task)
    start, end, repeat, spawn = (np.asarray(c, np.int64) for c in zip(*log.repeats))
    lines = [format_task_line(task_id, int(r), int(s), items) for r, s in zip(repeat, spawn)]
    prints = {int(t): [Print(line, TASK_PRINT_LEVEL)] for t, line in zip(start, lines)}
    if fmt == "mvd2":
        return _server_demo(rng, log, names, skins, prints)
    demo = _client_demo(rng, log, names, skins, 0, prints=prints)
    sf = demo.model.serverframes
    demo.repeats = pa.table({
        "task": pa.array(np.full(len(start), task_id), pa.int32()),
        "repeat": pa.array(repeat, pa.int32()), "spawn": pa.array(spawn, pa.int16()),
        "frame_index": pa.array(start, pa.int32()), "end_index": pa.array(end, pa.int32()),
        "serverframe": pa.array(sf[start], pa.int32()), "end_serverframe": pa.array(sf[end], pa.int32()),
        "line": pa.array(lines, pa.string())})
    return demo


# --------------------------------------------------------------------------
# Corpora
# --------------------------------------------------------------------------


def demo_path(out_dir: Path, seed: int, i: int, fmt: str = "dm2") -> Path:
    return Path(out_dir) / f"{MAP_NAME}-s{seed}-{i:04d}.{fmt}"


def task_demo_path(out_dir: Path, seed: int, task_id: int, fmt: str = "dm2") -> Path:
    return Path(out_dir) / f"{MAP_NAME}-s{seed}-task{task_id:04d}.{fmt}"


def _write_one(job: tuple) -> str:
    out_dir, seed, i, frames, players, fmt, compress, *task = job
    n_players = players or 2 + i % 2
    if task:
        spots, repeats = task
        demo = synth_task((seed, i, TASK_SEED), i, spots, repeats, fmt)
        data = encode_mvd2(demo.model) if fmt == "mvd2" else encode_dm2(demo.model)
        path = task_demo_path(Path(out_dir), seed, i, fmt)
    elif fmt == "mvd2":
        data = encode_mvd2(synth_mvd(seed=(seed, i), frames=frames, players=n_players).model)
    else:
        demo = synth_frames(seed=(seed, i), frames=frames, players=n_players, pov=i % n_players)
        data = encode_dm2(demo.model)
    if not task:
        path = demo_path(Path(out_dir), seed, i, fmt)
    if compress:
        data, path = gzip.compress(data, mtime=0), path.with_name(path.name + ".gz")
    path.write_bytes(data)
    return str(path)


def write_corpus(out_dir: str | Path, demos: int = 10, seed: int = 0, frames: int = 1500,
                 players: int | None = None, workers: int = 1, fmt: str = "dm2",
                 compress: bool = False, tasks: int = 0, repeats: int = 4) -> list[Path]:
    """Write ``demos`` synthetic demos on ``synth1`` into ``out_dir``; returns their paths.

    Demo ``i`` has 2 or 3 players (alternating, unless ``players`` is given),
    is recorded by client ``i % players`` (``fmt="dm2"``) or by the server
    (``fmt="mvd2"``: every player), and is seeded by ``(seed, i)``, so any one
    demo can be regenerated alone. ``compress`` writes ``.gz`` files;
    ``workers > 1`` writes in parallel processes.

    ``tasks`` > 0 adds that many task demos (after the ``demos``): tasks
    0..tasks-1 are drawn from ``(seed, TASK_SEED)`` (:func:`tasks.draw_tasks`),
    and task ``j`` gets one single-player demo, ``synth1-s<seed>-task<j>.dm2``
    seeded by ``(seed, j, TASK_SEED)``, holding all ``repeats`` repeats of it
    (:func:`synth_task`); ``frames`` and ``players`` do not apply to them. With
    ``tasks=0`` the corpus is the match demos alone, byte for byte as before.
    """
    if fmt not in ("dm2", "mvd2"):
        raise ValueError(f"fmt must be dm2 or mvd2, not {fmt!r}")
    if tasks < 0 or repeats < 1:
        raise ValueError("need tasks >= 0 and repeats >= 1")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = [(str(out_dir), seed, i, frames, players, fmt, compress) for i in range(demos)]
    if tasks:
        drawn = draw_tasks(np.random.default_rng([seed, TASK_SEED]), tasks)
        jobs += [(str(out_dir), seed, j, frames, players, fmt, compress, spots, repeats)
                 for j, spots in enumerate(drawn)]
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(workers) as pool:
            chunk = max(1, len(jobs) // (8 * workers))
            return [Path(p) for p in pool.map(_write_one, jobs, chunksize=chunk)]
    return [Path(_write_one(j)) for j in jobs]


def bench_corpus(out_dir: str | Path, demos: int = 1000, seed: int = 0, frames: int = 300,
                 workers: int = 1) -> list[Path]:
    """The scale-benchmark corpus: many short (30 s, ~25 KB) .dm2 demos from the same generator.

    Usage (bench): ``paths = bench_corpus(tmp, demos=1000, workers=os.cpu_count())``,
    then ingest ``tmp``. Measured: ~45 ms CPU per demo (1,000 demos: ~45 s on one
    core, 25 MB).
    """
    return write_corpus(out_dir, demos=demos, seed=seed, frames=frames, workers=workers)
