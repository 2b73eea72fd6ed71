"""The reference .dm2 decoder: block framing, the message loop, frame delta resolution.

A .dm2 is a client recording: blocks of ``int32 length`` + that many bytes
of server messages, ended by a length of -1. Framing (``iter_blocks``) is
kept apart from parsing (``messages.py``). Frames are decoded against the
frame named by ``deltaframe``, looked up in a 16-slot ring indexed by
``serverframe & 15`` and checked to really hold that frame; a frame whose
base is missing (or was itself invalid) is decoded from zero/baselines,
emitted with ``valid = False`` and counted, exactly once. Unlike the id client,
a frame that deltas from an invalid frame is itself invalid (the chain is
never trusted again until a no-delta frame).

The frame parser is ``Dm2State.decode_frame`` with ``parse_packet_entities``
(``demo/state.py``, shared with the game client); ``decode_dm2_python`` runs one
``messages.parse_*`` per message. It is the reference that the compiled path
(``dm2/scan.py``, ``dm2/fast.py``) equals, and the path that names the byte
offset of a fault.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator

from ..bytereader import ByteReader, DemoError
from ..columns import DemoColumns
from ..messages import DISPATCH_LIST
from ..protocol import DM2_END_OF_DEMO, MAX_MSGLEN, Svc
from ..state import Dm2State

_I32 = struct.Struct("<i").unpack_from
_SVC_SERVERDATA = int(Svc.SERVERDATA)


def iter_blocks(buf: bytes) -> Iterator[tuple[int, int]]:
    """Yield ``(start, end)`` of each message block; raise ``DemoError`` on bad framing.

    The -1 length ends the demo; a file that ends without it is truncated.
    """
    at, size = 0, len(buf)
    while True:
        if at + 4 > size:
            raise DemoError("file ends without the -1 end-of-demo marker", at)
        n = _I32(buf, at)[0]
        if n == DM2_END_OF_DEMO:
            return
        if n < 0 or n > MAX_MSGLEN:
            raise DemoError(f"block length {n} is not a demo block (max {MAX_MSGLEN})", at)
        if at + 4 + n > size:
            raise DemoError(f"block of {n} bytes runs past the end of the file", at)
        yield at + 4, at + 4 + n
        at += 4 + n


def decode_dm2_python(buf: bytes) -> DemoColumns:
    """The reference decoder: every message through ``messages.DISPATCH``."""
    cols = DemoColumns()
    cols.meta["format"] = "dm2"
    st = Dm2State(cols)
    dispatch = DISPATCH_LIST
    try:
        for start, end in iter_blocks(buf):
            r = ByteReader(buf, start, end)
            while r.offset < end:
                at = r.offset
                op = buf[at]
                r.offset = at + 1
                parser = dispatch[op]
                if op != _SVC_SERVERDATA and "protocol" not in cols.meta:
                    raise DemoError(f"first message is {op}, not svc_serverdata: not a demo", at)
                if parser is None:
                    raise DemoError(f"unknown server message {op}", at)
                parser(r, st)
                if st.ended:
                    break
            if st.ended:
                break
    except DemoError as exc:
        cols.add_error(exc.offset, exc.message)
    st.finish()
    return cols
