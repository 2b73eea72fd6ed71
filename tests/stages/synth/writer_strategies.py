"""Hypothesis strategies for demo frame models (shared by the writer tests)."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from stages.synth.demo_model import DemoModel, EntityTrack, Print, PlayerTrack, Sound

_WIDE = (0, 1, 200, 255, 256, 300, 32767, 32768, 65535, 65536, 1 << 20, (1 << 31) - 1, -1,
         -218959872)  # negative: packed laser colours (lights-base3.dm2)


def _sticky(rng, shape, p_change, draw_value, dtype):
    """Piecewise-constant columns: each frame keeps the last value or (p) draws a new one."""
    n = shape[0]
    out = np.zeros(shape, dtype)
    cur = np.asarray(draw_value(shape[1:]), dtype)
    for f in range(n):
        change = rng.random(shape[1:]) < p_change
        cur = np.where(change, np.asarray(draw_value(shape[1:]), dtype), cur)
        out[f] = cur
    return out


def random_player(rng: np.random.Generator, n: int) -> PlayerTrack:
    """A playerstate random walk with every field changing now and then."""
    p = PlayerTrack.zeros(n)
    walk = lambda size, step: np.cumsum(rng.integers(-step, step + 1, size), axis=0)  # noqa: E731
    p.origin[:] = np.clip(walk((n, 3), 320), -32768, 32767)
    p.velocity[:] = np.clip(walk((n, 3), 400), -32768, 32767)
    p.viewangles[:] = (walk((n, 3), 3000) + 32768) % 65536 - 32768
    p.delta_angles[:] = _sticky(rng, (n, 3), 0.05, lambda s: rng.integers(-32768, 32768, s), np.int16)
    for name, lo, hi in (("pm_type", 0, 5), ("pm_time", 0, 256), ("pm_flags", 0, 256),
                         ("gunindex", 0, 256), ("gunframe", 0, 256), ("fov", 0, 256),
                         ("rdflags", 0, 256)):
        getattr(p, name)[:] = _sticky(rng, (n,), 0.15, lambda s: rng.integers(lo, hi, s), np.int64)
    p.gravity[:] = _sticky(rng, (n,), 0.1, lambda s: rng.integers(-32768, 32768, s), np.int16)
    for name in ("viewoffset", "kick_angles", "gunoffset", "gunangles"):
        getattr(p, name)[:] = _sticky(rng, (n, 3), 0.1, lambda s: rng.integers(-128, 128, s), np.int8)
    p.blend[:] = _sticky(rng, (n, 4), 0.1, lambda s: rng.integers(0, 256, s), np.uint8)
    p.stats[:] = _sticky(rng, (n, 32), 0.08, lambda s: rng.integers(-32768, 32768, s), np.int16)
    return p


def random_entities(rng: np.random.Generator, n: int, numbers) -> EntityTrack:
    """Entities ``numbers`` coming and going, walking, changing model/frame/skin/effects."""
    walk = lambda size, step: np.cumsum(rng.integers(-step, step + 1, size), axis=0)  # noqa: E731
    n_ents = len(numbers)
    e = EntityTrack.zeros(n, np.asarray(numbers))
    e.present[:] = _sticky(rng, (n, n_ents), 0.2, lambda s: rng.random(s) < 0.7, bool)
    e.origin[:] = np.clip(walk((n, n_ents, 3), 200), -32768, 32767)
    e.angles[:] = _sticky(rng, (n, n_ents, 3), 0.3, lambda s: rng.integers(0, 256, s), np.uint8)
    for name in ("modelindex", "modelindex2", "modelindex3", "modelindex4", "sound"):
        getattr(e, name)[:] = _sticky(rng, (n, n_ents), 0.1, lambda s: rng.integers(0, 256, s), np.uint8)
    e.frame[:] = _sticky(rng, (n, n_ents), 0.3, lambda s: rng.choice([0, 5, 255, 256, 32767], s), np.int32)
    for name in ("skin", "effects", "renderfx"):
        getattr(e, name)[:] = _sticky(rng, (n, n_ents), 0.1, lambda s: rng.choice(_WIDE, s), np.int64)
    e.solid[:] = _sticky(rng, (n, n_ents), 0.1, lambda s: rng.choice([0, 31, 8290, 32767], s), np.int32)
    e.event[:] = np.where(rng.random((n, n_ents)) < 0.1, rng.integers(1, 256, (n, n_ents)), 0)
    return e


def random_model(seed: int, n_frames: int, n_ents: int, p_nodelta: float, p_drop: float,
                 max_back: int) -> DemoModel:
    """A frame sequence with random walks, random stat changes and entities coming and going."""
    rng = np.random.default_rng(seed)
    n = n_frames
    p = random_player(rng, n)

    numbers = np.sort(rng.choice(np.arange(1, 1024), n_ents, replace=False))
    e = random_entities(rng, n, numbers)

    b = EntityTrack.zeros(1, numbers)
    b.present[0] = rng.random(n_ents) < 0.5
    for name in ("modelindex", "frame", "skin", "effects", "renderfx", "solid", "sound"):
        getattr(b, name)[0] = np.where(b.present[0], getattr(e, name)[0], 0)
    b.origin[0] = np.where(b.present[0][:, None], e.origin[0], 0)

    serverframes = (int(rng.integers(1, 100000)) + np.arange(n)).astype(np.int32)
    back = rng.integers(1, max_back + 1, n)
    idx = np.arange(n) - back
    deltaframes = np.where(idx >= 0, serverframes[np.maximum(idx, 0)], -1)
    deltaframes[rng.random(n) < p_nodelta] = -1
    deltaframes[0] = -1
    dropped = rng.random(n) < p_drop
    dropped[0] = False
    reliable = {int(f): [Print(f"print {f}\n", 1)] for f in np.flatnonzero(rng.random(n) < 0.1)}
    unreliable = {int(f): [Sound(3, entity=1, channel=2, origin=(8, -8, 800))]
                  for f in np.flatnonzero(rng.random(n) < 0.1)}
    return DemoModel(playernum=int(rng.integers(0, 8)), serverframes=serverframes,
                     deltaframes=deltaframes.astype(np.int32), player=p, entities=e, baselines=b,
                     configstrings={0: "Random", 30: "8", 33: "maps/rand.bsp"}, levelname="Random",
                     dropped=dropped, reliable=reliable, unreliable=unreliable)


@st.composite
def demo_models(draw, max_frames: int = 40, max_ents: int = 8, drops: bool = True) -> DemoModel:
    return random_model(
        seed=draw(st.integers(0, 2**32 - 1)),
        n_frames=draw(st.integers(1, max_frames)),
        n_ents=draw(st.integers(0, max_ents)),
        p_nodelta=draw(st.sampled_from([0.0, 0.05, 0.5])),
        p_drop=draw(st.sampled_from([0.0, 0.0, 0.15])) if drops else 0.0,
        max_back=draw(st.integers(1, 15)),
    )


def expected_valid(model: DemoModel) -> np.ndarray:
    """Which written frames a correct reader can decode (its delta base arrived and was valid)."""
    base = model.delta_index()
    valid = np.zeros(model.n_frames, bool)
    for i in range(model.n_frames):
        if model.dropped[i]:
            continue
        valid[i] = base[i] < 0 or (not model.dropped[base[i]] and valid[base[i]])
    return valid


def entity_track(ents, fi: np.ndarray, n: int) -> EntityTrack:
    """A decoded ``entities`` table (polars) back into the writer's wire-unit track;
    ``fi`` is each row's frame position in the track of ``n`` frames."""
    numbers = np.unique(ents["number"].to_numpy())
    e = EntityTrack.zeros(n, numbers)
    ei = np.searchsorted(numbers, ents["number"].to_numpy())
    e.present[fi, ei] = True
    for name in ("modelindex", "modelindex2", "skin", "effects", "renderfx", "solid", "sound",
                 "event"):
        getattr(e, name)[fi, ei] = ents[name].to_numpy()
    e.frame[fi, ei] = ents["anim_frame"].to_numpy()
    for k, a in enumerate("xyz"):
        e.origin[fi, ei, k] = (ents[f"origin_{a}"].to_numpy() * 8).round()
        e.angles[fi, ei, k] = (ents[f"angle_{a}"].to_numpy() * 256 / 360).round().astype(np.int64) % 256
    return e
