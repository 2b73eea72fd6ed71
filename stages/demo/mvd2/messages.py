"""MVD message bodies that differ from protocol 34, the svc payloads MVD wraps,
and the MVD specifics of building the tables.

* ``parse_packet_playerstate``: the MVD "packet" playerstate (``PPS`` bits),
  unlike protocol 34's ``svc_playerinfo``: no velocity, pm_flags, pm_time,
  gravity or delta angles, and stats only when ``PPS.STATS`` is set.
* ``parse_svc_payload``: the protocol-34 server messages that unicast and
  multicast records wrap (prints, layouts, temp entities, muzzle flashes,
  sounds ...), read by the .dm2 reader's own parsers (``messages.DISPATCH``)
  through a :class:`PayloadView`. The wrapper gives the exact payload length,
  so an op that has no business in a payload ends it without guessing (as
  q2pro's MVD client does); the caller resumes after the payload.

* :class:`MvdColumns`: ``DemoColumns`` with what an MVD lacks or keeps
  elsewhere (no velocity, frames counted from the stream, player entities
  placed from their playerstates), and ``pickup_events``.

States are the flat raw-integer lists of ``delta.PLAYER_FIELDS``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pyarrow as pa

from schemas import ingest as S

from ..bytereader import ANGLE16_SCALE, COORD_SCALE, ByteReader, DemoError
from ..columns import DemoColumns
from ..delta import P, STATS0, parse_stats
from ..messages import DISPATCH
from ..protocol import CS_ITEMS, CS_PLAYERSKINS, FRAME_TIME_S, PM_NORMAL, STAT_PICKUP_STRING, Svc
from ..protocol_mvd import PPS

# ---------------------------------------------------------------------------
# packet playerstate
# ---------------------------------------------------------------------------

_PPS_M_TYPE = int(PPS.M_TYPE)
_PPS_M_ORIGIN = int(PPS.M_ORIGIN)
_PPS_M_ORIGIN2 = int(PPS.M_ORIGIN2)
_PPS_VIEWOFFSET = int(PPS.VIEWOFFSET)
_PPS_VIEWANGLES = int(PPS.VIEWANGLES)
_PPS_VIEWANGLE2 = int(PPS.VIEWANGLE2)
_PPS_KICKANGLES = int(PPS.KICKANGLES)
_PPS_WEAPONINDEX = int(PPS.WEAPONINDEX)
_PPS_WEAPONFRAME = int(PPS.WEAPONFRAME)
_PPS_GUNOFFSET = int(PPS.GUNOFFSET)
_PPS_GUNANGLES = int(PPS.GUNANGLES)
_PPS_BLEND = int(PPS.BLEND)
_PPS_FOV = int(PPS.FOV)
_PPS_RDFLAGS = int(PPS.RDFLAGS)
_PPS_STATS = int(PPS.STATS)

_PT, _PO, _VOFS, _VANG, _KICK = P["pm_type"], P["origin_x"], P["viewoffset_x"], P["pitch"], P["kick_pitch"]
_GUN, _GFRAME, _GOFS, _GANG = P["gunindex"], P["gunframe"], P["gunoffset_x"], P["gunangle_x"]
_BLEND, _FOV, _RDF = P["blend_r"], P["fov"], P["rdflags"]
_POSE = np.array([P["origin_x"], P["origin_y"], P["origin_z"], P["pitch"], P["yaw"]])


def parse_packet_playerstate(r: ByteReader, s: list[int], bits: int) -> None:
    """Apply the MVD playerstate fields named by ``bits`` to ``s`` in place.

    The caller has read the player number and the u16 ``bits``. An MVD
    playerstate always deltas against the player's previous state (kept even
    while the player is out of the game), never against a numbered frame.
    """
    if bits & _PPS_M_TYPE:
        s[_PT] = r.u8()
    if bits & _PPS_M_ORIGIN:
        s[_PO] = r.i16()
        s[_PO + 1] = r.i16()
    if bits & _PPS_M_ORIGIN2:
        s[_PO + 2] = r.i16()
    if bits & _PPS_VIEWOFFSET:
        s[_VOFS:_VOFS + 3] = (r.i8(), r.i8(), r.i8())
    if bits & _PPS_VIEWANGLES:
        s[_VANG] = r.i16()
        s[_VANG + 1] = r.i16()
    if bits & _PPS_VIEWANGLE2:
        s[_VANG + 2] = r.i16()
    if bits & _PPS_KICKANGLES:
        s[_KICK:_KICK + 3] = (r.i8(), r.i8(), r.i8())
    if bits & _PPS_WEAPONINDEX:
        s[_GUN] = r.u8()
    if bits & _PPS_WEAPONFRAME:
        s[_GFRAME] = r.u8()
    if bits & _PPS_GUNOFFSET:
        s[_GOFS:_GOFS + 3] = (r.i8(), r.i8(), r.i8())
    if bits & _PPS_GUNANGLES:
        s[_GANG:_GANG + 3] = (r.i8(), r.i8(), r.i8())
    if bits & _PPS_BLEND:
        s[_BLEND:_BLEND + 4] = (r.u8(), r.u8(), r.u8(), r.u8())
    if bits & _PPS_FOV:
        s[_FOV] = r.u8()
    if bits & _PPS_RDFLAGS:
        s[_RDF] = r.u8()
    if bits & _PPS_STATS:
        parse_stats(r, s)


# ---------------------------------------------------------------------------
# svc payloads of unicast / multicast records
# ---------------------------------------------------------------------------

#: protocol-34 messages a game sends through unicast/multicast; anything else
#: (serverdata, frames, downloads ...) cannot be in a payload and ends it
PAYLOAD_OPS: frozenset[int] = frozenset({
    Svc.MUZZLEFLASH, Svc.MUZZLEFLASH2, Svc.TEMP_ENTITY, Svc.LAYOUT, Svc.INVENTORY, Svc.NOP,
    Svc.SOUND, Svc.PRINT, Svc.STUFFTEXT, Svc.CENTERPRINT,
})


class PayloadView:
    """The part of ``dm2.Dm2State`` the protocol-34 parsers use, for one payload.

    ``playernum`` is the client a unicast is addressed to (``None`` for a
    multicast): the .dm2 parsers record it as the event's ``client``.
    """

    __slots__ = ("cols", "frame", "playernum", "names", "_maxclients")

    def __init__(self, cols: DemoColumns, frame: int, playernum: int | None,
                 names: dict[int, str], maxclients: int) -> None:
        self.cols = cols
        self.frame = frame
        self.playernum = playernum
        self.names = names
        self._maxclients = maxclients

    def maxclients(self) -> int:
        return self._maxclients


def parse_svc_payload(r: ByteReader, view: PayloadView) -> bool:
    """Record the events of the svc messages in ``r`` (one payload).

    Returns False when the payload ended early: an op that has no business
    in a payload, or a message our protocol-34 parsers cannot read (e.g. a
    mod's temp entity). The payload's length is exact, so the stream stays in
    step either way; the caller counts such payloads. An svc_configstring in a
    unicast is that player's private value (q2pro keeps it per player): a
    ``configstring`` event, never the global table.
    """
    try:
        while r.remaining > 0:
            op = r.u8()
            if op == Svc.CONFIGSTRING:
                index = r.u16()
                view.cols.add_event(view.frame, "configstring", client=view.playernum,
                                    index=index, text=r.string())
            elif op in PAYLOAD_OPS:
                DISPATCH[op](r, view)  # type: ignore[arg-type]
            else:
                return False
    except DemoError:
        return False
    return True


# ---------------------------------------------------------------------------
# tables
# ---------------------------------------------------------------------------

#: frames columns an MVD does not carry: null, never a made-up zero
NULL_FRAME_COLUMNS = ("velocity_x", "velocity_y", "velocity_z", "pm_flags")
#: null too when no playerstate ever carried a gun index (q2pro's sv_mvd_nogun, on by
#: default, leaves gun fields out; the player entity's skin still names the vwep)
GUN_FRAME_COLUMNS = ("gunindex", "weapon")
_FRAME_TYPES = {f.name: f.type for f in S.FRAMES}


class MvdColumns(DemoColumns):
    """``DemoColumns`` with the MVD's differences, applied at build time.

    ``n_frames`` counts frame messages (a frame with nobody in the game is
    still a frame); ``frames`` gets nulls for what the stream lacks and
    ``time_s`` from frame 0; in-game players' entities get their origin and
    angles from the playerstate (set ``player_entities`` before building).
    """

    def __init__(self) -> None:
        super().__init__()
        self.mvd_frames = 0
        self.gun_seen = False  # some playerstate carried PPS.WEAPONINDEX
        #: entity row -> (raw x, y, z, view pitch, view yaw) of its in-game player
        self.player_entities: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def n_frames(self) -> int:
        return self.mvd_frames

    def _patch_frame_columns(self, cols: dict[str, Any]) -> None:
        n = len(cols["frame"])
        for name in NULL_FRAME_COLUMNS + (() if self.gun_seen else GUN_FRAME_COLUMNS):
            held = cols[name]  # (a dictionary column stays one: the type the table holds)
            cols[name] = pa.nulls(n, held.type if isinstance(held, pa.Array) else _FRAME_TYPES[name])
        cols["time_s"] = cols["frame"] * FRAME_TIME_S  # frame 0 is the first frame of the demo

    def _entity_pose(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """A player entity's pose: what its patched columns hold."""
        if self.player_entities is None or not len(self.player_entities[0]):
            return np.zeros(0, np.int32), np.zeros((0, 0), np.int64)
        rows, pose = self.player_entities
        at = np.full(n, -1, np.int32)
        at[rows] = np.arange(len(rows), dtype=np.int32)
        return at, pose

    def _patch_entity_columns(self, cols: dict[str, Any], src: np.ndarray) -> None:
        """q2pro's ``Com_PlayerToEntityState``: origin, pitch / 3, yaw, roll 0 (in place,
        on the float32 columns before the table is built)."""
        if self.player_entities is None or not len(self.player_entities[0]):
            return
        at, pose = self._entity_pose(int(max(self.player_entities[0].max(), src.max(initial=0))) + 1)
        pick = at[src]  # table row -> its pose, or -1
        hit = np.flatnonzero(pick >= 0)
        pose = pose[pick[hit]]
        new = {"origin_x": pose[:, 0] * COORD_SCALE, "origin_y": pose[:, 1] * COORD_SCALE,
               "origin_z": pose[:, 2] * COORD_SCALE, "angle_x": deg16(pose[:, 3]) / 3.0,
               "angle_y": deg16(pose[:, 4]), "angle_z": np.zeros(len(hit))}
        for name, values in new.items():
            cols[name][hit] = values

    def demo_row(self, demo_id: str, path: str, **facts: Any) -> dict[str, Any]:
        row = super().demo_row(demo_id, path, **facts)
        row["duration_s"] = max(self.mvd_frames - 1, 0) * FRAME_TIME_S
        return row


def player_entities(p_frame: np.ndarray, p_client: np.ndarray, p_state: np.ndarray,
                    e_frame: np.ndarray, e_number: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Entity rows of in-game ``PM_NORMAL`` players and their raw pose (x, y, z, pitch, yaw).

    The writer omits such an entity's origin and angles (``MSG_ES_FIRSTPERSON``);
    the client restores them from the playerstate of the same frame.
    """
    sel = np.flatnonzero(p_state[:, P["pm_type"]] == PM_NORMAL)
    key = p_frame[sel] * 256 + p_client[sel]
    if len(key) > 1 and (key[1:] < key[:-1]).any():  # (snapshots come in frame order)
        order = np.argsort(key, kind="stable")
        key, sel = key[order], sel[order]
    if not len(key):
        return np.zeros(0, np.int64), np.zeros((0, 5), np.int64)
    cand = np.flatnonzero((e_number >= 1) & (e_number <= 256))  # could be a client's entity
    ekey = e_frame[cand] * 256 + (e_number[cand] - 1)
    at = np.minimum(np.searchsorted(key, ekey), len(key) - 1)
    hit = key[at] == ekey
    # only the five pose columns of the hit rows are gathered (not whole states)
    return cand[hit], p_state[sel[at[hit]][:, None], _POSE]


def pickup_events(cols: DemoColumns, client: np.ndarray, frame: np.ndarray,
                  states: np.ndarray) -> None:
    """Pickup events: a player's ``STAT_PICKUP_STRING`` turning to a new item.

    The stat holds the configstring index (``CS_ITEMS + item``) of the item
    last picked up while its icon shows; a change to such a value is a pickup
    (picking up the same item again while it still shows is invisible). Item
    names are the configstrings at the end (item strings are set per map).
    """
    order = np.lexsort((frame, client))
    c, f, v = client[order], frame[order], states[order, STATS0 + STAT_PICKUP_STRING]
    prev = np.r_[0, v[:-1]]
    prev[np.r_[True, c[1:] != c[:-1]]] = 0  # each player starts with nothing shown
    for i in np.flatnonzero((v != prev) & (v >= CS_ITEMS) & (v < CS_PLAYERSKINS)):
        item = cols.configstrings[int(v[i])]  # one Python step per pickup, not per frame
        cols.add_event(int(f[i]), "pickup", client=int(c[i]), index=int(v[i]), item=item, text=item)


def deg16(raw: np.ndarray) -> np.ndarray:
    """i16 wire angles -> degrees in [-180, 180)."""
    return (((raw + 32768) % 65536) - 32768) * ANGLE16_SCALE


def finish_arrays(cols: MvdColumns, p_frame: np.ndarray, p_client: np.ndarray,
                  p_state: np.ndarray, e_frame: np.ndarray, e_number: np.ndarray,
                  e_state: np.ndarray, entities: tuple[np.ndarray, np.ndarray] | None = None,
                  rows: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """Player and entity snapshot columns into ``cols``, with player entities and pickups
    (``entities``: ``player_entities`` of these arrays when the caller has it already;
    ``rows``: each entity row's state row of ``e_state`` and freshness, see
    ``DemoColumns.add_entity_arrays``; default: one state per row)."""
    n = len(p_frame)
    cols.add_frame_arrays(p_client, np.zeros(n, bool), p_frame, np.ones(n, bool), p_state)
    cols.add_entity_arrays(e_frame, e_number, e_state, *(rows or (None, None)))
    cols.player_entities = (entities if entities is not None
                            else player_entities(p_frame, p_client, p_state, e_frame, e_number))
    pickup_events(cols, p_client, p_frame, p_state)


def check_range(value: int, limit: int, what: str, offset: int) -> int:
    """``value`` if ``0 <= value < limit``, else a ``DemoError`` naming ``what``."""
    if not 0 <= value < limit:
        raise DemoError(f"{what} {value} out of range [0, {limit})", offset)
    return value


def atoi(s: str | None) -> int:
    """C ``atoi``: leading integer of ``s``, 0 if none."""
    digits = ""
    for ch in (s or "").strip():
        if ch.isdigit() or (not digits and ch in "+-"):
            digits += ch
        else:
            break
    try:
        return int(digits)
    except ValueError:
        return 0
