"""The fast .dm2 path: the compiled scan's arrays into ``DemoColumns``.

``scan.scan`` decodes every frame and the frequent messages (muzzle flashes,
temp entities, sounds, configstring indices) in compiled code; here its arrays
become columns and event blocks, and the rare messages it only located (prints,
layouts, serverdata...) go through the reference parsers of ``messages.py``, in
stream order. Returns None for a file the scan cannot decode to the end.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from ..bytereader import ByteReader, DemoError
from ..columns import DemoColumns, repeat_string
from ..fastevents import IS_FAST_OP, add_side_events, nul_strings, rows_as_of, values_as_of
from ..messages import DISPATCH_LIST
from ..protocol import (CS_ITEMS, CS_MAXCLIENTS, CS_PLAYERSKINS, MAX_CLIENTS, MAX_CONFIGSTRINGS,
                        Svc)
from .reference import _PICKUP, Dm2State, _int_or_0
from .scan import ERR as FAST_ERR
from .scan import scan_bytes

_SVC_SPAWNBASELINE = int(Svc.SPAWNBASELINE)
_SVC_CONFIGSTRING = int(Svc.CONFIGSTRING)


def decode_dm2_fast(buf: bytes) -> DemoColumns | None:
    """Frames, muzzle flashes, temp entities, sounds and configstrings from the compiled
    scan, the other messages through the Python parsers; None when the file has a
    fault (the caller then uses the Python path)."""
    (status, _, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne,
     side, ns) = scan_bytes(buf)
    if status == FAST_ERR:
        return None
    cols = DemoColumns()
    cols.meta["format"] = "dm2"
    st = Dm2State(cols)
    side, sf = side[:ns], f_sf[:nf]
    sf_list = sf.tolist()
    cs = side[side[:, 0] == _SVC_CONFIGSTRING]
    cs_index = cs[:, 5]
    if ((cs_index < 0) | (cs_index >= MAX_CONFIGSTRINGS)).any():
        return None
    cs_values = nul_strings(buf, cs[:, 1] + 3, cs[:, 4])
    skins = (cs_index >= CS_PLAYERSKINS) & (cs_index < CS_PLAYERSKINS + MAX_CLIENTS)
    # in the loop: the messages the Python parsers read, and player names in arrival order
    # (an obituary is told by the names of that moment)
    loop = ~IS_FAST_OP[side[:, 0]]
    loop[np.nonzero(side[:, 0] == _SVC_CONFIGSTRING)[0][~skins]] = False
    skin_name = {start: cs_values[i].split("\\", 1)[0]
                 for i, start in zip(np.flatnonzero(skins).tolist(), cs[skins, 1].tolist())}
    try:
        for op, start, end, before, after, index in side[loop][:, :6].tolist():
            st.frame = sf_list[before - 1] if before else -1
            st.frames_seen = before
            cols.event_key = start
            if op == _SVC_CONFIGSTRING:
                st.names[index - CS_PLAYERSKINS] = skin_name[start]
            elif op != _SVC_SPAWNBASELINE:  # baselines were decoded by the scan
                r = ByteReader(buf, start + 1, end)
                DISPATCH_LIST[op](r, st)
                if r.offset != after:
                    return None
    except DemoError:
        return None
    before = cs[:, 3]
    cs_frame = np.where(before == 0, -1, sf[np.minimum(before, nf - 1)] if nf else -1)
    if nf:
        cs_frame = np.where((before > 0) & (before >= nf), sf[-1] + 1, cs_frame)
    cols.set_configstring_rows(cs_frame.tolist(), cs_index.tolist(), cs_values)
    items = (cs_index >= CS_ITEMS) & (cs_index < CS_PLAYERSKINS)

    def item_names(k: np.ndarray, index: np.ndarray) -> pa.Array:
        """A pickup in frame k is named by the item's value once k frames were decoded."""
        picked = np.zeros(MAX_CONFIGSTRINGS, bool)
        picked[index] = True
        rows = np.flatnonzero(items & picked[cs_index])  # only the items picked up
        return values_as_of(k + 1, index, before[rows], cs_index[rows],
                            [cs_values[i] for i in rows.tolist()])

    _fast_pickups(cols, st, f_ps[:nf, _PICKUP], f_valid[:nf], sf, f_off[:nf], item_names)
    _fast_events(cols, st, side, sf, cs, cs_values)
    cols.add_frame_arrays(np.full(nf, st.playernum, np.int64), np.ones(nf, bool), sf,
                          f_valid[:nf], f_ps[:nf])
    cols.add_entity_arrays(e_frame[:ne], e_num[:ne], e_st[:ne])
    return cols


def _fast_pickups(cols: DemoColumns, st: Dm2State, stat: np.ndarray, valid: np.ndarray,
                  sf: np.ndarray, offs: np.ndarray, item_names) -> None:
    """``check_pickup`` over all valid frames at once; ``item_names(k, index)`` names the
    items ``index`` picked up in frames ``k`` (frame positions in the demo)."""
    idx = np.nonzero(valid)[0]
    vs = stat[idx]
    prev = np.concatenate([[0], vs[:-1]])
    hit = idx[(vs != prev) & (vs >= CS_ITEMS) & (vs < CS_PLAYERSKINS)]
    n = len(hit)
    item = item_names(hit, stat[hit])
    cols.add_event_block(offs[hit], {
        "frame": sf[hit], "kind": repeat_string("pickup", n),
        "client": np.full(n, st.playernum, np.int16), "index": stat[hit].astype(np.int32),
        "item": item, "text": item})


def _fast_events(cols: DemoColumns, st: Dm2State, side: np.ndarray, sf: np.ndarray,
                 cs: np.ndarray, cs_values: list[str]) -> None:
    """Event blocks for the scan-decoded muzzle flashes, temp entities and sounds."""
    side = side[IS_FAST_OP[side[:, 0]]]
    before, key = side[:, 3], side[:, 1]
    frame = np.where(before > 0, sf[np.maximum(before - 1, 0)] if len(sf) else -1, -1)
    fields = side[:, 5:11]
    # maxclients (which flashes are players') as it stood when each message arrived
    mc = np.flatnonzero(cs[:, 5] == CS_MAXCLIENTS)
    rows = rows_as_of(key, np.full(len(key), CS_MAXCLIENTS), cs[mc, 1], cs[mc, 5])
    maxclients = np.array([_int_or_0(cs_values[i]) for i in mc.tolist()] + [0], np.int64)[rows]
    add_side_events(cols, side[:, 0], key, frame, fields, maxclients,
                    (cs[:, 1], cs[:, 5], cs_values))


