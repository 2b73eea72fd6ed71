"""Reading .dm2 (protocol 34 client recordings).

``reference.py`` is the plain-Python decoder (block framing, message loop, the
frame parser ``Dm2State.decode_frame``); ``scan.py`` the compiled scan of the
same wire format and ``fast.py`` its glue; both give identical tables (tested).
"""

from __future__ import annotations

from ..columns import DemoColumns
from .fast import decode_dm2_fast
from .reference import decode_dm2_python, iter_blocks

__all__ = ["decode_dm2", "decode_dm2_fast", "decode_dm2_python", "iter_blocks"]


def decode_dm2(buf: bytes, *, path: str = "", fast: bool | None = None) -> DemoColumns:
    """Decode a whole .dm2 buffer; faults end decoding with one ``errors`` entry.

    See ``reader.py`` for the decoder contract. ``fast`` (the default) first
    tries the compiled path (``fast.py``); a file it cannot decode to the end is
    decoded by the reference path, which names the fault.
    """
    if fast is None or fast:
        cols = decode_dm2_fast(buf)
        if cols is not None:
            return cols
    return decode_dm2_python(buf)
