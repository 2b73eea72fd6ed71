"""MVD message bodies that differ from protocol 34, and the svc payloads MVD wraps.

* ``parse_packet_playerstate``: the MVD "packet" playerstate (``PPS`` bits),
  unlike protocol 34's ``svc_playerinfo``: no velocity, pm_flags, pm_time,
  gravity or delta angles, and stats only when ``PPS.STATS`` is set.
* ``parse_svc_payload``: the protocol-34 server messages that unicast and
  multicast records wrap (prints, layouts, temp entities, muzzle flashes,
  sounds ...), read by the .dm2 reader's own parsers (``messages.DISPATCH``)
  through a :class:`PayloadView`. The wrapper gives the exact payload length,
  so an op that has no business in a payload ends it without guessing (as
  q2pro's MVD client does); the caller resumes after the payload.

States are the flat raw-integer lists of ``delta.PLAYER_FIELDS``.
"""

from __future__ import annotations

from .bytereader import ByteReader
from .columns import DemoColumns
from .delta import P, parse_stats
from .messages import DISPATCH
from .protocol import PPS, Svc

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


def parse_svc_payload(r: ByteReader, view: PayloadView) -> int:
    """Record the events of the svc messages in ``r`` (one payload); return how many ops
    were read. An svc_configstring in a unicast is that player's private value
    (q2pro keeps it per player): a ``configstring`` event, never the global table."""
    n = 0
    while r.remaining > 0:
        op = r.u8()
        if op == Svc.CONFIGSTRING:
            index = r.u16()
            view.cols.add_event(view.frame, "configstring", client=view.playernum, index=index,
                                text=r.string())
        elif op in PAYLOAD_OPS:
            DISPATCH[op](r, view)  # type: ignore[arg-type]
        else:
            return n
        n += 1
    return n
