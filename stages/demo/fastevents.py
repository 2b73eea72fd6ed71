"""Event rows of the messages the compiled scans decode themselves, as whole columns.

Muzzle flashes, temp entities and sounds are the frequent messages (thousands
per demo), prints and layouts the next (hundreds). The scans of ``dm2/scan.py`` and
``mvd2/scan.py`` decode their fields into rows of ``side_fields`` layout, or locate
their strings; here those rows become event blocks, the same rows
``messages.parse_*`` and ``mvd2.reference.MvdDecoder._parse_sound`` would add one by one
(tested: the fast and the reference paths give equal tables).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from .bytereader import COORD_SCALE
from .columns import DemoColumns
from .eventtable import Coded, Nullable
from .messages import parse_obituary
from .protocol import CS_PLAYERSKINS, CS_SOUNDS, MAX_CLIENTS, MAX_SOUNDS, PRINT_MEDIUM, TE, Svc
from .protocol_mvd import Mvd

#: "no value" in a decoded field (the scans' ``NONE``)
NONE = -(1 << 40)
#: op of an MVD sound record among svc ops (an MVD sound also names the player it comes from)
MVD_SOUND = 256 + int(Mvd.SOUND)
FAST_OPS = np.array([Svc.MUZZLEFLASH, Svc.MUZZLEFLASH2, Svc.TEMP_ENTITY, Svc.SOUND, MVD_SOUND],
                    np.int64)
#: op -> is one of FAST_OPS (a table lookup: np.isin costs a sort on every call)
IS_FAST_OP = np.zeros(512, bool)
IS_FAST_OP[FAST_OPS] = True
_KINDS = pa.array(["muzzleflash", "temp_entity", "sound"], pa.string())
#: texts of muzzle flashes (player, monster), then temp entity names by type (a u8; null
#: where unknown), as codes into ``_TEXT_VALUES``; a demo's sound names follow them
_TEXT_LIST = ["player", "monster"] + [{int(t): t.name.lower() for t in TE}.get(k) for k in range(256)]
_TEXT_VALUES = pa.array([t for t in _TEXT_LIST if t is not None], pa.string())
_TEXT_CODES = np.cumsum([t is not None for t in _TEXT_LIST]) - 1
_TEXT_CODES[[t is None for t in _TEXT_LIST]] = -1
_MZ, _MZ2, _TE, _SND = int(Svc.MUZZLEFLASH), int(Svc.MUZZLEFLASH2), int(Svc.TEMP_ENTITY), int(Svc.SOUND)
#: the text messages the scans decode, and the kind of event each makes
_TEXT_KIND = {int(Svc.PRINT): "print", int(Svc.LAYOUT): "layout", int(Svc.STUFFTEXT): "stufftext",
              int(Svc.CENTERPRINT): "centerprint", int(Svc.CONFIGSTRING): "configstring"}
TEXT_OPS = tuple(_TEXT_KIND)
IS_TEXT_OP = np.zeros(512, bool)
IS_TEXT_OP[list(_TEXT_KIND)] = True
_TEXT_KINDS = pa.array(list(_TEXT_KIND.values()) + ["obituary"], pa.string())
_TEXT_KIND_CODE = np.full(512, -1, np.int64)
_TEXT_KIND_CODE[list(_TEXT_KIND)] = np.arange(len(_TEXT_KIND))
_OBITUARY = len(_TEXT_KIND)
_PRINT, _CONFIGSTRING = int(Svc.PRINT), int(Svc.CONFIGSTRING)


def rows_as_of(key: np.ndarray, index: np.ndarray, h_key: np.ndarray,
               h_index: np.ndarray) -> np.ndarray:
    """For each query (stream position ``key``, configstring ``index``), the row of the
    history ``h_*`` that last set that index before that position: what a client's
    table held when the message arrived; ``len(h_key)`` where none did."""
    key, index, h_key, h_index = (np.asarray(a, np.int64) for a in (key, index, h_key, h_index))
    n_values = len(h_key)
    if not n_values:
        return np.full(len(key), n_values, np.int64)
    order = np.lexsort((h_key, h_index))
    hk = h_index[order] * (1 << 40) + h_key[order]
    at = np.maximum(np.searchsorted(hk, index * (1 << 40) + key, side="left") - 1, 0)
    hit = (h_index[order][at] == index) & (hk[at] < index * (1 << 40) + key)
    return np.where(hit, order[at], n_values)


def values_as_of(key: np.ndarray, index: np.ndarray, h_key: np.ndarray, h_index: np.ndarray,
                 h_value: list[str]) -> Coded:
    """``rows_as_of`` as the values themselves (null where none was set)."""
    rows = rows_as_of(key, index, h_key, h_index)
    return Coded(np.where(rows == len(h_key), -1, rows), pa.array(h_value, pa.string()))


def add_side_events(cols: DemoColumns, op: np.ndarray, key: np.ndarray, frame: np.ndarray,
                    fields: np.ndarray, maxclients: int, configstrings: tuple) -> None:
    """One event block of the decoded messages, in stream order: ``op`` (``FAST_OPS``),
    stream position ``key``, ``frame``, and ``fields`` (n, 6) as ``fastmessages.side_fields``
    lays them out. ``configstrings`` = (stream positions, indices, values) of the
    configstrings set: they name each sound as it was when it was heard."""
    if not len(op):
        return
    f0, f1, f2 = fields[:, 0], fields[:, 1], fields[:, 2]
    mz, te = (op == _MZ) | (op == _MZ2), op == _TE
    snd = (op == _SND) | (op == MVD_SOUND)
    cs_key, cs_index, cs_value = configstrings
    sounds = np.flatnonzero((cs_index >= CS_SOUNDS) & (cs_index < CS_SOUNDS + MAX_SOUNDS))
    if len(sounds) < len(cs_index):  # only the sound names go into the text table
        cs_key, cs_index = cs_key[sounds], cs_index[sounds]
        cs_value = [cs_value[i] for i in sounds.tolist()]
    sound_row = np.full(len(op), -1, np.int64)  # (sound indices are u8 < MAX_SOUNDS)
    hit = rows_as_of(key[snd], f1[snd] + CS_SOUNDS, cs_key, cs_index)
    sound_row[snd] = np.where(hit == len(cs_key), -1, hit + len(_TEXT_VALUES))
    text = np.where(op == _MZ, 0, np.where(op == _MZ2, 1, np.where(te, _TEXT_CODES[2 + (f0 & 255)],
                                                                   sound_row)))
    client = np.where(mz, f0, f2) - 1  # the firing player, or the player a sound comes from
    is_client = ((op == _MZ) & (f0 <= maxclients)) | ((op == MVD_SOUND) & (f2 >= 1) & (f2 <= maxclients))
    entity = np.where(mz, f0, np.where(te, f1, f2))
    pos = np.where(te[:, None], fields[:, 2:5], fields[:, 3:6])
    cols.add_event_block(key, {
        "frame": frame, "kind": Coded(np.where(mz, 0, np.where(te, 1, 2)), _KINDS),
        "client": Nullable(client, ~is_client),
        "text": Coded(text, pa.concat_arrays([_TEXT_VALUES, pa.array(cs_value, pa.string())])),
        "level": np.where(mz, f1, f0), "index": Nullable(f1, ~snd),
        "entity": Nullable(entity, entity == NONE),
        **{axis: Nullable(pos[:, k] * COORD_SCALE, mz | (pos[:, k] == NONE))
           for k, axis in enumerate("xyz")}})


def add_text_events(cols: DemoColumns, buf: bytes, op: np.ndarray, key: np.ndarray,
                    frame: np.ndarray, client: np.ndarray, fields: np.ndarray,
                    configstrings: tuple) -> None:
    """The events of decoded text messages (prints, layouts, stufftexts, centerprints,
    private configstrings), as ``messages.parse_*`` make them, in one block: ``client`` is
    the unicast's (-1: none), ``fields`` (level or index, string offset, offset after its
    NUL). A death message also gives an obituary, told by the player names of that moment
    (``configstrings``: (stream positions, indices, values) of those set)."""
    if not len(op):
        return
    f0 = fields[:, 0]
    text = nul_strings(buf, fields[:, 1], fields[:, 2])
    texts = pa.array(text, pa.string())
    is_print = op == _PRINT
    cols.add_event_block(key, {
        "frame": frame, "kind": Coded(_TEXT_KIND_CODE[op], _TEXT_KINDS),
        "client": Nullable(client, client < 0), "text": Coded(np.arange(len(op)), texts),
        "level": Nullable(f0, ~is_print), "index": Nullable(f0, op != _CONFIGSTRING)})
    deaths = np.flatnonzero(is_print & (f0 == PRINT_MEDIUM)).tolist()
    told = _obituaries(key[deaths], [text[i] for i in deaths], *configstrings)
    obits = [(i, o) for i, o in zip(deaths, told) if o is not None]
    if obits:
        rows = np.array([i for i, _ in obits])
        attacker, target = (np.array([o[k] for _, o in obits]) for k in (0, 1))
        means = pa.array([o[2] for _, o in obits], pa.string())
        cols.add_event_block(key[rows], {
            "frame": frame[rows], "kind": Coded(np.full(len(rows), _OBITUARY), _TEXT_KINDS),
            "client": attacker, "text": Coded(rows, texts), "level": f0[rows], "attacker": attacker,
            "target": target, "means": Coded(np.arange(len(rows)), means)})


def _obituaries(keys: np.ndarray, texts: list[str], cs_key: np.ndarray, cs_index: np.ndarray,
                cs_value: list[str]) -> list[tuple[int, int, str] | None]:
    """``messages.parse_obituary`` of each text at its stream position (ascending), with the
    names the player skins set before it gave."""
    skins = np.flatnonzero((cs_index >= CS_PLAYERSKINS) & (cs_index < CS_PLAYERSKINS + MAX_CLIENTS))
    history = sorted(zip(cs_key[skins].tolist(), skins.tolist()))  # (stable: arrival order)
    names: dict[int, str] = {}
    out, h = [], 0
    for k, text in zip(keys.tolist(), texts):
        while h < len(history) and history[h][0] < k:
            row = history[h][1]
            name = cs_value[row].split("\\", 1)[0]
            client = int(cs_index[row]) - CS_PLAYERSKINS
            if name:
                names[client] = name
            else:
                names.pop(client, None)
            h += 1
        out.append(parse_obituary(text, names))
    return out


def nul_strings(buf: bytes, starts: np.ndarray, ends: np.ndarray) -> list[str]:
    """``buf[s:e - 1].decode("latin-1")`` for each NUL-terminated string ``buf[s:e]`` (the
    NUL at ``e - 1``), gathered and decoded at once rather than one slice each."""
    if not len(starts):
        return []
    lens = ends - starts
    pos = np.repeat(starts - np.cumsum(lens) + lens, lens) + np.arange(int(lens.sum()))
    return np.frombuffer(buf, np.uint8)[pos].tobytes().decode("latin-1").split("\0")[:-1]
