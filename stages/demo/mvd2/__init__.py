"""Reading Q2PRO multi-view demos (.mvd2, MVD protocol 37).

``reference.py`` is the plain-Python decoder (``MvdDecoder``: one small handler
per MVD message), ``messages.py`` the MVD message bodies and table specifics,
``protocol.py`` the MVD constants; ``scan.py`` is the compiled scan and
``fast.py`` its glue. Both paths give identical tables (tested).
"""

from __future__ import annotations

from ..protocol import MVD_MAGIC
from .fast import decode_fast
from .messages import MvdColumns
from .reference import MvdDecoder, decode_mvd2_python

__all__ = ["MvdDecoder", "decode_fast", "decode_mvd2", "decode_mvd2_python"]


def decode_mvd2(buf: bytes, *, path: str = "", fast: bool | None = None) -> MvdColumns:
    """Decode a whole (inflated) .mvd2 buffer into columns (``reader.py`` contract).

    The first fault ends decoding with one ``errors`` entry at its byte
    offset; everything decoded before it is kept. ``fast`` (the default)
    first tries the compiled path (``fast.py``); a file it cannot decode to
    the end goes through the reference path, which names the fault.

    Parameters
    ----------
    buf : bytes
        The whole file, gunzipped.
    path : str
        For messages only.
    fast : bool, optional
        Force (True) or skip (False) the compiled path.

    Returns
    -------
    MvdColumns
        Filled columns; ``reader.decode_bytes`` adds ids and status and calls
        ``to_tables``.
    """
    if fast is None or fast:
        cols = decode_fast(buf) if buf[:4] == MVD_MAGIC else None
        if cols is not None:
            return cols
    return decode_mvd2_python(buf)
