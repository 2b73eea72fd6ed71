"""The frame model a .dm2 is written from: one demo as columns of wire integers.

A demo is held the way the server holds it before encoding: per server frame
the recording player's full playerstate and the full state of every entity the
client sees, all in *wire units* (coords in 1/8 qu, view angles in 1/65536
turn, entity angles in 1/256 turn), so that writing and reading back is exact
and a round-trip test can compare integers. The writer derives every delta
from these full states, exactly as a server does; nothing here is a delta.

Arrays are columnar (frames first) so the writer and the synthetic generator
work on whole columns with numpy, never per byte in Python.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stages.demo.protocol import MAX_STATS, PRINT_HIGH, SND

COORD = 8.0  # wire coord units per qu
ANGLE16 = 65536.0 / 360.0  # wire units per degree, view angles
ANGLE8 = 256.0 / 360.0  # wire units per degree, entity angles

#: playerstate fields in wire order: name -> (trailing shape, dtype)
PLAYER_FIELDS: dict[str, tuple[tuple[int, ...], type]] = {
    "pm_type": ((), np.uint8),
    "origin": ((3,), np.int16),
    "velocity": ((3,), np.int16),
    "pm_time": ((), np.uint8),
    "pm_flags": ((), np.uint8),
    "gravity": ((), np.int16),
    "delta_angles": ((3,), np.int16),
    "viewoffset": ((3,), np.int8),  # 1/4 qu
    "viewangles": ((3,), np.int16),
    "kick_angles": ((3,), np.int8),  # 1/4 degree
    "gunindex": ((), np.uint8),
    "gunframe": ((), np.uint8),
    "gunoffset": ((3,), np.int8),
    "gunangles": ((3,), np.int8),
    "blend": ((4,), np.uint8),
    "fov": ((), np.uint8),
    "rdflags": ((), np.uint8),
    "stats": ((MAX_STATS,), np.int16),
}

#: entity_state_t fields the protocol carries: name -> (trailing shape, dtype).
#: frame/skin/effects/renderfx/solid are kept below 2**15 / 2**31 by the
#: producers so that signed reads (MSG_ReadShort/ReadLong) give them back.
ENTITY_FIELDS: dict[str, tuple[tuple[int, ...], type]] = {
    "modelindex": ((), np.uint8),
    "modelindex2": ((), np.uint8),
    "modelindex3": ((), np.uint8),
    "modelindex4": ((), np.uint8),
    "frame": ((), np.int32),
    "skin": ((), np.int64),
    "effects": ((), np.int64),
    "renderfx": ((), np.int64),
    "origin": ((3,), np.int16),
    "angles": ((3,), np.uint8),
    "sound": ((), np.uint8),
    "event": ((), np.uint8),  # never persists: a client zeroes it when not sent
    "solid": ((), np.int32),
}


def _zeros(spec: dict, lead: tuple[int, ...]) -> dict[str, np.ndarray]:
    return {name: np.zeros(lead + tail, dtype) for name, (tail, dtype) in spec.items()}


@dataclass
class PlayerTrack:
    """The recording player's full playerstate per frame (wire units)."""

    pm_type: np.ndarray
    origin: np.ndarray
    velocity: np.ndarray
    pm_time: np.ndarray
    pm_flags: np.ndarray
    gravity: np.ndarray
    delta_angles: np.ndarray
    viewoffset: np.ndarray
    viewangles: np.ndarray
    kick_angles: np.ndarray
    gunindex: np.ndarray
    gunframe: np.ndarray
    gunoffset: np.ndarray
    gunangles: np.ndarray
    blend: np.ndarray
    fov: np.ndarray
    rdflags: np.ndarray
    stats: np.ndarray

    @classmethod
    def zeros(cls, n_frames: int) -> PlayerTrack:
        return cls(**_zeros(PLAYER_FIELDS, (n_frames,)))

    def __len__(self) -> int:
        return len(self.pm_type)


@dataclass
class EntityTrack:
    """Full state of entities ``numbers`` per frame; ``present[f, e]`` says who is sent."""

    numbers: np.ndarray  # (E,) ascending entity numbers, 1 .. MAX_EDICTS-1
    present: np.ndarray  # (F, E) bool
    modelindex: np.ndarray
    modelindex2: np.ndarray
    modelindex3: np.ndarray
    modelindex4: np.ndarray
    frame: np.ndarray
    skin: np.ndarray
    effects: np.ndarray
    renderfx: np.ndarray
    origin: np.ndarray  # (F, E, 3)
    angles: np.ndarray  # (F, E, 3)
    sound: np.ndarray
    event: np.ndarray
    solid: np.ndarray

    @classmethod
    def zeros(cls, n_frames: int, numbers) -> EntityTrack:
        numbers = np.asarray(numbers, np.int32)
        if numbers.size and (np.any(np.diff(numbers) <= 0) or numbers[0] < 1):
            raise ValueError("entity numbers must be ascending and >= 1")
        lead = (n_frames, len(numbers))
        return cls(numbers=numbers, present=np.zeros(lead, bool), **_zeros(ENTITY_FIELDS, lead))

    def state(self, name: str) -> np.ndarray:
        return getattr(self, name)


# --------------------------------------------------------------------------
# Messages besides the frame itself
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Print:
    """svc_print: ``level`` (PRINT_*) and text (obituaries are PRINT_MEDIUM)."""

    text: str
    level: int = PRINT_HIGH


@dataclass(frozen=True)
class CenterPrint:
    text: str


@dataclass(frozen=True)
class StuffText:
    text: str


@dataclass(frozen=True)
class ConfigString:
    """A configstring set mid-demo (e.g. a player joining)."""

    index: int
    value: str


@dataclass(frozen=True)
class Sound:
    """svc_sound on ``entity``/``channel``; ``origin`` in wire coords or None."""

    soundnum: int
    entity: int = 0
    channel: int = 0
    volume: int | None = None  # 0..255
    attenuation: int | None = None  # 0..255 (/64)
    offset: int | None = None  # ms
    origin: tuple[int, int, int] | None = None

    @property
    def flags(self) -> int:
        bits = 0
        if self.volume is not None:
            bits |= SND.VOLUME
        if self.attenuation is not None:
            bits |= SND.ATTENUATION
        if self.origin is not None:
            bits |= SND.POS
        if self.entity:
            bits |= SND.ENT
        if self.offset is not None:
            bits |= SND.OFFSET
        return int(bits)


@dataclass(frozen=True)
class MuzzleFlash:
    """svc_muzzleflash: a player's weapon fired (``weapon`` is an MZ_* number)."""

    entity: int
    weapon: int


Message = Print | CenterPrint | StuffText | ConfigString | Sound | MuzzleFlash


@dataclass
class DemoModel:
    """One .dm2 worth of server frames as seen by client ``playernum``.

    ``deltaframes[i]`` is the serverframe frame ``i`` is delta-coded against
    (-1: none, start from zeros/baselines); it must be a frame of this model
    at most 15 frames back. ``dropped[i]`` frames are simulated (others may
    delta from them) but not written, like packets lost on the way to the
    recording client. ``reliable[i]`` messages go before frame ``i``'s
    svc_frame in its block (prints, configstrings: the netchan puts
    reliable data first), ``unreliable[i]`` after its entities (sounds).
    """

    playernum: int
    serverframes: np.ndarray
    deltaframes: np.ndarray
    player: PlayerTrack
    entities: EntityTrack
    baselines: EntityTrack  # one frame: present[0, e] = entity e has a baseline
    configstrings: dict[int, str] = field(default_factory=dict)
    gamedir: str = ""
    levelname: str = ""
    servercount: int = 1
    areabits: bytes = b"\xff"
    dropped: np.ndarray | None = None
    reliable: dict[int, list[Message]] = field(default_factory=dict)
    unreliable: dict[int, list[Message]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.serverframes)
        if self.dropped is None:
            self.dropped = np.zeros(n, bool)
        if len(self.deltaframes) != n or len(self.player) != n or self.entities.present.shape[0] != n:
            raise ValueError("serverframes, deltaframes, player and entities differ in length")
        if not np.array_equal(self.baselines.numbers, self.entities.numbers):
            raise ValueError("baselines must list the same entity numbers as entities")

    @property
    def n_frames(self) -> int:
        return len(self.serverframes)

    def delta_index(self) -> np.ndarray:
        """Row index of each frame's delta base, -1 where none; checks the window."""
        sf = np.asarray(self.serverframes, np.int64)
        df = np.asarray(self.deltaframes, np.int64)
        pos = np.searchsorted(sf, df)
        pos_c = np.clip(pos, 0, len(sf) - 1)
        has = df > 0
        ok = (sf[pos_c] == df) & (df < sf) & (sf - df < 16)
        if np.any(has & ~ok):
            bad = int(np.flatnonzero(has & ~ok)[0])
            raise ValueError(f"frame {sf[bad]} deltas from {df[bad]}, not a frame 1..15 back")
        return np.where(has, pos_c, -1)
