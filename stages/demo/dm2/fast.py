"""The fast .dm2 path: the compiled scan's arrays into ``DemoColumns``.

``scan.scan`` decodes every frame and the frequent messages (muzzle flashes,
temp entities, sounds, configstring indices) in compiled code; here its arrays
become columns and event blocks. Text messages (prints, layouts, stufftexts,
centerprints) it located become one block too, their strings decoded at once; the
rare others (serverdata, downloads...) go through the reference parsers of
``messages.py``, in stream order. Returns None for a file the scan cannot decode to
the end.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from ..bytereader import ByteReader, DemoError
from ..columns import DemoColumns
from ..eventtable import Coded
from ..fastevents import (IS_FAST_OP, IS_TEXT_OP, NONE, add_side_events, add_text_events, nul_strings,
                          rows_as_of, values_as_of)
from ..fastmessages import SIDE_ROW, rows
from ..messages import DISPATCH_LIST
from ..protocol import (CS_ITEMS, CS_MAXCLIENTS, CS_PLAYERSKINS, MAX_CLIENTS, MAX_CONFIGSTRINGS,
                        Svc)
from ..state import PICKUP_STAT, Dm2State, int_or_0
from .scan import ERR as FAST_ERR
from .scan import scan_bytes

_SVC_SPAWNBASELINE = int(Svc.SPAWNBASELINE)
_SVC_CONFIGSTRING, _SVC_PRINT = int(Svc.CONFIGSTRING), int(Svc.PRINT)
_PICKUP_KIND = pa.array(["pickup"], pa.string())


def decode_dm2_fast(buf: bytes) -> DemoColumns | None:
    """Frames, muzzle flashes, temp entities, sounds and configstrings from the compiled
    scan, the other messages through the Python parsers; None when the file has a
    fault (the caller then uses the Python path)."""
    r = scan_bytes(buf)
    if r.status == FAST_ERR:
        return None
    cols = DemoColumns()
    cols.meta["format"] = "dm2"
    st = Dm2State(cols)
    side, sf = rows(r.side, SIDE_ROW), r.serverframe
    nf = len(sf)
    sf_list = sf.tolist()
    cs = np.compress(side["op"] == _SVC_CONFIGSTRING, side)  # (a mask on records: 7x slower)
    cs_index = cs["fields"][:, 0]
    if ((cs_index < 0) | (cs_index >= MAX_CONFIGSTRINGS)).any():
        return None
    cs_values = nul_strings(buf, cs["start"] + 3, cs["after"])
    skins = (cs_index >= CS_PLAYERSKINS) & (cs_index < CS_PLAYERSKINS + MAX_CLIENTS)
    # in the loop: the messages the Python parsers read (not the baselines, which the scan
    # decoded), and player names in arrival order (an obituary is told by the names of
    # that moment)
    text = IS_TEXT_OP[side["op"]] & (side["op"] != _SVC_CONFIGSTRING)  # prints, layouts ...
    loop = ~IS_FAST_OP[side["op"]] & ~text & (side["op"] != _SVC_SPAWNBASELINE)
    loop[np.flatnonzero(side["op"] == _SVC_CONFIGSTRING)[~skins]] = False
    skin_name = {start: cs_values[i].split("\\", 1)[0]
                 for i, start in zip(np.flatnonzero(skins).tolist(), cs["start"][skins].tolist())}
    todo = np.compress(loop, side)
    try:
        for op, start, end, before, after, index in zip(
                *(todo[name].tolist() for name in ("op", "start", "end", "before", "after")),
                todo["fields"][:, 0].tolist()):
            st.frame = sf_list[before - 1] if before else -1
            st.frames_seen = before
            cols.event_key = start
            if op == _SVC_CONFIGSTRING:
                st.names[index - CS_PLAYERSKINS] = skin_name[start]
            else:
                reader = ByteReader(buf, start + 1, end)
                DISPATCH_LIST[op](reader, st)
                if reader.offset != after:
                    return None
    except DemoError:
        return None
    before = cs["before"]
    cs_frame = np.where(before == 0, -1, sf[np.minimum(before, nf - 1)] if nf else -1)
    if nf:
        cs_frame = np.where((before > 0) & (before >= nf), sf[-1] + 1, cs_frame)
    cols.set_configstring_rows(cs_frame, cs_index, cs_values)
    items = (cs_index >= CS_ITEMS) & (cs_index < CS_PLAYERSKINS)

    def item_names(k: np.ndarray, index: np.ndarray) -> Coded:
        """A pickup in frame k is named by the item's value once k frames were decoded."""
        picked = np.zeros(MAX_CONFIGSTRINGS, bool)
        picked[index] = True
        hit = np.flatnonzero(items & picked[cs_index])  # only the items picked up
        return values_as_of(k + 1, index, before[hit], cs_index[hit],
                            [cs_values[i] for i in hit.tolist()])

    _fast_pickups(cols, st, r.playerstate[:, PICKUP_STAT], r.valid, sf, r.frame_offset, item_names)
    _fast_events(cols, st, side, sf, cs, cs_values)
    _text_events(cols, st, buf, np.compress(text, side), sf, cs, cs_values)
    cols.add_frame_arrays(np.full(nf, st.playernum, np.int64), np.ones(nf, bool), sf, r.valid,
                          r.playerstate)
    cols.add_entity_arrays(r.entity_frame, r.entity_number, r.states, r.entity_state, r.entity_fresh)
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
        "frame": sf[hit], "kind": Coded(np.zeros(n, np.int32), _PICKUP_KIND),
        "client": np.full(n, st.playernum), "index": stat[hit], "item": item, "text": item})


def _text_events(cols: DemoColumns, st: Dm2State, buf: bytes, texts: np.ndarray, sf: np.ndarray,
                 cs: np.ndarray, cs_values: list[str]) -> None:
    """Prints, layouts, stufftexts and centerprints (``texts``: their side rows) as the
    events ``messages.parse_*`` make, at once (obituaries told by the names of the time)."""
    op, start, before = texts["op"], texts["start"], texts["before"]
    is_print = op == _SVC_PRINT
    level = np.where(is_print, np.frombuffer(buf, np.uint8)[np.minimum(start + 1, len(buf) - 1)], NONE)
    fields = np.stack([level, start + 1 + is_print, texts["after"]], axis=1)
    frame = np.where(before > 0, sf[np.maximum(before - 1, 0)] if len(sf) else -1, -1)
    add_text_events(cols, buf, op, start, frame, np.full(len(op), st.playernum), fields,
                    (cs["start"], cs["fields"][:, 0], cs_values))


def _fast_events(cols: DemoColumns, st: Dm2State, side: np.ndarray, sf: np.ndarray,
                 cs: np.ndarray, cs_values: list[str]) -> None:
    """Event blocks for the scan-decoded muzzle flashes, temp entities and sounds
    (``side``, ``cs``: side rows of all messages and of the configstrings)."""
    side = np.compress(IS_FAST_OP[side["op"]], side)
    before, key = side["before"], side["start"]
    frame = np.where(before > 0, sf[np.maximum(before - 1, 0)] if len(sf) else -1, -1)
    # maxclients (which flashes are players') as it stood when each message arrived
    cs_index = cs["fields"][:, 0]
    mc = np.flatnonzero(cs_index == CS_MAXCLIENTS)
    at = rows_as_of(key, np.full(len(key), CS_MAXCLIENTS), cs["start"][mc], cs_index[mc])
    maxclients = np.array([int_or_0(cs_values[i]) for i in mc.tolist()] + [0], np.int64)[at]
    add_side_events(cols, side["op"], key, frame, side["fields"], maxclients,
                    (cs["start"], cs_index, cs_values))
