"""A protocol-34 ``.dm2`` of what a live client receives, as id's client records one.

``CL_Record``: the first blocks hold ``svc_serverdata`` (server count offset by
0x10000 and the attract flag set, as every recorded demo has them), every
non-empty configstring, every spawn baseline and the ``precache`` stufftext, in
blocks of at most ``MAX_BLOCK`` bytes. ``CL_WriteDemoMessage``: after that,
each received netchan payload is one block, starting with the message that
holds the first frame without a delta base (``demowaiting``: the client asks
for one by acknowledging no frame), so the demo decodes from its first frame.
:meth:`Recorder.print` adds an ``svc_print`` block of the client's own (the
demonstrator names its task so); ``close`` writes the -1 end marker; a connection that dies leaves the file
without it, and ingest reads it as ``partial``. Every block is flushed at
once, so a killed bot leaves what it saw on disk.

Baselines are written as the server sent them: the bytes of each
``svc_spawnbaseline`` are the same ``MSG_WriteDeltaEntity`` from the null
state that ``CL_Record`` would re-encode from the decoded baseline.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import BinaryIO

from ..demo.bytereader import ByteReader
from ..demo.netprotocol import MAX_PACKETLEN
from ..demo.protocol import DM2_END_OF_DEMO, PRINT_HIGH, PROTOCOL_VERSION_DEFAULT, Svc
from ..synth.dm2_writer import ByteWriter

DEMO_SERVERCOUNT_OFFSET = 0x10000  # id's CL_Record: the demo's server count never matches a live one
MAX_BLOCK = MAX_PACKETLEN


class Recorder:
    """Writes one ``.dm2``; :meth:`header` once connected, then :meth:`message` per payload."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: BinaryIO | None = open(self.path, "wb")
        self.waiting = True  # until a frame without delta base arrives
        self.blocks = 0
        self.closed_cleanly = False

    def _block(self, data: bytes) -> None:
        if self._f is None:
            return
        self._f.write(struct.pack("<i", len(data)) + data)
        self._f.flush()
        self.blocks += 1

    def header(self, serverdata: bytes, configstrings: list[str | None],
               baselines: dict[int, bytes]) -> None:
        """The CL_Record blocks from the connection's state.

        ``serverdata`` is the received message (op included), ``configstrings``
        the current table, ``baselines`` the received svc_spawnbaseline messages.
        """
        r = ByteReader(serverdata, 1)
        r.i32()  # protocol: 34, or the connection would not exist
        servercount = r.i32()
        r.u8()  # the live attract flag
        gamedir, playernum, level = r.string(), r.i16(), r.string()
        w = ByteWriter()
        w.u8(Svc.SERVERDATA)
        w.i32(PROTOCOL_VERSION_DEFAULT)
        w.i32(servercount + DEMO_SERVERCOUNT_OFFSET)
        w.u8(1)  # demos are attract loops
        w.string(gamedir)
        w.i16(playernum)
        w.string(level)
        messages = [bytes(w.buf)]
        for index, value in enumerate(configstrings):
            if value:
                cs = ByteWriter()
                cs.u8(Svc.CONFIGSTRING)
                cs.i16(index)
                cs.string(value)
                messages.append(bytes(cs.buf))
        messages += [baselines[n] for n in sorted(baselines)]
        tail = ByteWriter()
        tail.u8(Svc.STUFFTEXT)
        tail.string("precache\n")
        messages.append(bytes(tail.buf))
        block = bytearray()
        for m in messages:
            if block and len(block) + len(m) > MAX_BLOCK:
                self._block(bytes(block))
                block = bytearray()
            block += m
        self._block(bytes(block))

    def message(self, payload: bytes) -> None:
        """One received netchan payload (call after it was parsed; skipped while waiting)."""
        if not self.waiting and payload:
            self._block(payload)

    def print(self, text: str, level: int = PRINT_HIGH) -> None:
        """One ``svc_print`` block: ingest reads it as an ``events`` row of kind ``print``
        (before the first frame it is filed under frame -1)."""
        w = ByteWriter()
        w.u8(Svc.PRINT)
        w.u8(level)
        w.string(text)
        self._block(bytes(w.buf))

    def close(self, clean: bool = True) -> None:
        """End the file: the -1 marker when ``clean``, none when the connection died."""
        if self._f is None:
            return
        if clean:
            self._f.write(struct.pack("<i", DM2_END_OF_DEMO))
            self.closed_cleanly = True
        self._f.close()
        self._f = None
