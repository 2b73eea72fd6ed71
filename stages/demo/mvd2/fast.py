"""The fast .mvd2 path: the compiled scan's arrays into ``MvdColumns``.

``scan.scan`` decodes every frame body, the sounds, prints, and the payloads made
only of muzzle flashes, temp entities, sounds and text messages; the messages it
only located (serverdata, configstrings, other payloads) are read here, in stream
order, by the reference decoder's own handlers (``reference.MvdDecoder``),
configstring values gathered at once. None for a file the scan cannot decode
to the end (the reference path then names the fault).
"""

from __future__ import annotations

import numpy as np

from ..bytereader import ByteReader, DemoError
from ..fastevents import IS_TEXT_OP, add_side_events, add_text_events, nul_strings
from ..fastmessages import rows
from ..protocol_mvd import Mvd
from .messages import MvdColumns, finish_arrays
from .reference import MvdDecoder
from .scan import OK, PAD, SIDE_ROW, scan_bytes
from .wire import FX_ROW, configstring_list

_SERVERDATA, _CONFIGSTRING = int(Mvd.SERVERDATA), int(Mvd.CONFIGSTRING)


def decode_fast(buf: bytes) -> MvdColumns | None:
    """The whole file through ``scan`` and the Python message handlers; None on any fault."""
    b = np.frombuffer(buf + bytes(PAD), dtype=np.uint8)
    r = scan_bytes(b, len(buf))
    if r.status != OK:
        return None
    cols = MvdColumns()
    cols.meta.update(format="mvd2", playernum=-1)
    cols.gun_seen = bool(r.gun_seen)
    dec = MvdDecoder(buf, cols)
    history = _side_messages(dec, cols, buf, b, rows(r.side, SIDE_ROW))
    if history is None:
        return None
    cols.mvd_frames = r.n_frames
    _fx_events(cols, rows(r.fx, FX_ROW), dec.maxclients, buf, *history)
    cols.event_key = len(buf)  # pickups follow every message (as in the Python path)
    finish_arrays(cols, r.player_frame, r.player_client, r.player_state, r.entity_frame,
                  r.entity_number, r.states, entities=(r.pose_row, r.pose),
                  rows=(r.entity_state, r.entity_fresh))
    return cols


def _side_messages(dec, cols: MvdColumns, buf: bytes, b: np.ndarray, side: np.ndarray):
    """The messages the scan left, through the Python decoder's handlers in stream order
    (each run of configstrings at once, from values gathered at once); -> the history of
    configstrings set (stream positions, indices, values), or None if a message does not
    read as located."""
    is_cs = side["op"] == _CONFIGSTRING
    at = side["start"][is_cs]
    cs_index = (b[at + 1].astype(np.int64) | (b[at + 2].astype(np.int64) << 8)).tolist()
    cs_value = nul_strings(buf, at + 3, side["after"][is_cs])
    # runs of rows alike (configstrings or not): [start, stop) of each
    cut = np.flatnonzero(is_cs[1:] != is_cs[:-1]) + 1
    runs = zip(np.concatenate([[0], cut]).tolist(), np.concatenate([cut, [len(side)]]).tolist())
    ops, extras, starts, ends, befores, block_befores, afters = (
        side[name].tolist() for name in SIDE_ROW.names)
    key, index, value = [], [], []
    c = 0  # configstrings handed over
    try:
        for first, stop in runs:
            if stop > first and ops[first] == _CONFIGSTRING:
                got = slice(c, c + stop - first)
                c = got.stop
                # each holds from MvdDecoder.frame_count as it is read: its ``before``
                dec.set_configstrings(befores[first:stop], cs_index[got], cs_value[got])
                key += starts[first:stop]
                index += cs_index[got]
                value += cs_value[got]
                continue
            for i in range(first, stop):
                op, extra, at, end, after = ops[i], extras[i], starts[i], ends[i], afters[i]
                cols.mvd_frames, dec.block_frame = befores[i], block_befores[i]
                cols.event_key = at  # events sort by stream position among the scan's blocks
                r = ByteReader(buf, at + 1, end)
                if op == _SERVERDATA:
                    read = _serverdata(dec, r, extra, b, buf)
                    if read is None or read[0] != after:
                        return None
                    last_value = dict(zip(*read[1:]))  # the table the serverdata leaves, by index
                    for k in sorted(last_value):
                        key.append(at), index.append(k), value.append(last_value[k])
                    continue
                dec.handler(op)(r, extra)
                if r.offset != after:
                    return None
    except DemoError:
        return None
    return np.asarray(key, np.int64), np.asarray(index, np.int64), value


def _serverdata(dec, r: ByteReader, extra: int, b: np.ndarray, buf: bytes):
    """``MvdDecoder.parse_serverdata_header`` with the configstrings located by compiled
    code and decoded at once; -> (offset after them, their indices, their values), or None
    if they do not read."""
    dummy, cs_frame = dec.start_serverdata(r, extra)
    index, start, stop, after = configstring_list(b, r.offset, r.end)
    if after < 0:
        return None
    index, values = index.tolist(), nul_strings(buf, start, stop)
    dec.set_configstrings([cs_frame] * len(index), index, values)
    dec.end_serverdata(dummy, after - 2)
    return after, index, values


def _fx_events(cols: MvdColumns, fx: np.ndarray, maxclients: int, buf: bytes, cs_key: np.ndarray,
               cs_index: np.ndarray, cs_value: list[str | None]) -> None:
    """Event blocks of the scan-decoded rows; a message's frame is that of its block
    (``MvdDecoder._event_frame``)."""
    before = fx["before"]
    frame = np.where(before > fx["block_before"], before - 1, before)
    text = IS_TEXT_OP[fx["op"]]
    history = (cs_key, cs_index, cs_value)
    effects = ~text
    add_side_events(cols, fx["op"][effects], fx["start"][effects], frame[effects],
                    fx["fields"][effects], maxclients, history)
    add_text_events(cols, buf, fx["op"][text], fx["start"][text], frame[text], fx["client"][text],
                    fx["fields"][text], history)
