"""Columnar accumulators a decoder fills, turned into ``schemas.ingest`` tables.

Decoders append raw wire integers (playerstates and entity states as the flat
tuples of ``delta.py``, or whole state matrices from the compiled scans); units,
names and lookups are applied to whole columns once, in ``to_tables`` (the
state matrices are split into typed columns in one pass by ``tablekernels``).
Both the .dm2 and the .mvd2 decoder fill a :class:`DemoColumns`; the reader adds
the file-level facts (``demo_id``, path, status).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pyarrow as pa

from schemas import ingest as S

from .arrays import (concat_columns, dictionary_column, matrix, n_distinct, pooled, repeated,
                     table)
from .delta import ENTITY_FIELDS, PLAYER_FIELDS
from .eventtable import events_columns
from .changes import change_rows
from .tablekernels import split_entities, split_players
from .protocol import CS_MODELS, CS_NAME, FRAME_TIME_S, MAX_CONFIGSTRINGS, MAX_MODELS, MAX_STATS

EVENT_FIELDS: tuple[str, ...] = ("frame", "kind", "client", "text", "level", "attacker", "target",
                                 "means", "item", "index", "entity", "x", "y", "z")
_EVENT_FIELD_SET = frozenset(EVENT_FIELDS[2:])
_DEMO_ROW = pa.struct(list(S.DEMOS))  # a ``demos`` row as one struct value
_NO_ERRORS = S.ERRORS.empty_table()  # (tables are immutable: one serves every clean demo)


class DemoColumns:
    """Rows of one demo, kept as Python lists until ``to_tables``.

    ``meta`` holds what the decoder learnt about the demo: ``protocol``,
    ``game_dir``, ``playernum``, ``format``. ``configstrings`` is the current
    configstring table (index -> value), used to resolve model names.
    """

    def __init__(self) -> None:
        self.meta: dict[str, Any] = {}
        self.configstrings: list[str | None] = [None] * MAX_CONFIGSTRINGS
        self._f_client: list[int] = []
        self._f_pov: list[bool] = []
        self._f_frame: list[int] = []
        self._f_valid: list[bool] = []
        self._f_state: list[tuple[int, ...]] = []
        self._e_frame: list[int] = []
        self._e_number: list[int] = []
        self._e_state: list[tuple[int, ...]] = []
        self._f_chunks: list[tuple[np.ndarray, ...]] = []  # (client, pov, frame, valid, states)
        self._e_chunks: list[tuple[np.ndarray, ...]] = []  # (frame, number, states, state, fresh)
        self._events: list[tuple[int, str, dict[str, Any]]] = []
        self._event_keys: list[int] = []
        self._event_blocks: list[tuple[np.ndarray, dict[str, Any]]] = []
        #: stream position stamped on the next ``add_event`` rows; events are ordered
        #: by it when vectorised blocks (``add_event_block``) are mixed in
        self.event_key = 0
        self._cs: dict[str, list] = {"frame": [], "index": [], "value": []}  # one at a time
        self._cs_blocks: list[tuple[np.ndarray, np.ndarray, list[str]]] = []  # many, before them
        self._cs_flushed = 0  # rows in _cs_blocks
        self.errors: list[tuple[int, str]] = []
        #: (demo_id, that id repeated), sliced for every table
        self._ids: tuple[str, pa.DictionaryArray] | None = None
        self._model_table: tuple[list, np.ndarray, pa.Array] | None = None  # names, slots, values
        self._changes: tuple[np.ndarray, ...] | None = None  # the entities table's rows

    # ---- filling ------------------------------------------------------

    def add_frame(self, client: int, pov: bool, frame: int, valid: bool,
                  state: tuple[int, ...]) -> None:
        """One player's playerstate (``delta.PLAYER_FIELDS`` order) in one server frame."""
        self._f_client.append(client)
        self._f_pov.append(pov)
        self._f_frame.append(frame)
        self._f_valid.append(valid)
        self._f_state.append(state)

    def add_entities(self, frame: int, numbers: Sequence[int],
                     states: Sequence[tuple[int, ...]]) -> None:
        """All entities present in ``frame`` after delta decoding."""
        self._e_frame.extend([frame] * len(numbers))
        self._e_number.extend(numbers)
        self._e_state.extend(states)

    def add_frame_arrays(self, client: np.ndarray, pov: np.ndarray, frame: np.ndarray,
                         valid: np.ndarray, states: np.ndarray) -> None:
        """Many frames at once; ``states`` is (n, len(PLAYER_FIELDS)) raw integers."""
        self._flush_frames()
        self._f_chunks.append((client, pov, frame, valid, states))

    def add_entity_arrays(self, frame: np.ndarray, number: np.ndarray, states: np.ndarray,
                          state: np.ndarray | None = None, fresh: np.ndarray | None = None) -> None:
        """Many entity rows at once; ``states`` holds rows of len(ENTITY_FIELDS) raw
        integers: row i's is ``states[state[i]]`` (default: the i-th), with its event
        only where ``fresh[i]`` (default: everywhere)."""
        self._flush_entities()
        if state is None:
            state, fresh = np.arange(len(number), dtype=np.int32), np.ones(len(number), bool)
        self._e_chunks.append((frame, number, states, state, fresh))

    def _flush_frames(self) -> None:
        if len(self._f_frame):
            self._f_chunks.append((np.asarray(self._f_client, np.int64),
                                   np.asarray(self._f_pov, bool),
                                   np.asarray(self._f_frame, np.int64),
                                   np.asarray(self._f_valid, bool),
                                   matrix(self._f_state, len(PLAYER_FIELDS))))
            self._f_client, self._f_pov, self._f_frame, self._f_valid, self._f_state = \
                [], [], [], [], []

    def _flush_entities(self) -> None:
        if len(self._e_frame):  # (subclasses may have put arrays here)
            n = len(self._e_frame)
            self._e_chunks.append((np.asarray(self._e_frame, np.int64),
                                   np.asarray(self._e_number, np.int64),
                                   matrix(self._e_state, len(ENTITY_FIELDS)),
                                   np.arange(n, dtype=np.int32), np.ones(n, bool)))
            self._e_frame, self._e_number, self._e_state = [], [], []

    def _frame_columns(self) -> tuple[np.ndarray, ...]:
        self._flush_frames()
        cols = concat_columns(self._f_chunks, (np.int64, bool, np.int64, bool, np.int64),
                       len(PLAYER_FIELDS))
        self._f_chunks = [cols]  # concatenated once, however often it is asked for
        return cols

    def _entity_columns(self) -> tuple[np.ndarray, ...]:
        """(frame, number, states, state, fresh) of all entity rows, as one chunk."""
        self._flush_entities()
        chunks = self._e_chunks
        if len(chunks) != 1:
            if not chunks:
                chunks = [(np.zeros(0, np.int64), np.zeros(0, np.int64),
                           np.zeros((0, len(ENTITY_FIELDS)), np.int64), np.zeros(0, np.int32),
                           np.zeros(0, bool))]
            offsets = np.cumsum([0] + [len(c[2]) for c in chunks[:-1]])
            chunks = [(np.concatenate([c[0] for c in chunks]), np.concatenate([c[1] for c in chunks]),
                       np.concatenate([c[2] for c in chunks]),
                       np.concatenate([c[3] + k for c, k in zip(chunks, offsets)]).astype(np.int32),
                       np.concatenate([c[4] for c in chunks]))]
        self._e_chunks = chunks
        return chunks[0]

    def _demo_ids(self, demo_id: str, n: int) -> pa.Array:
        """``demo_id`` n times (``repeated``), sliced from one column shared by all tables."""
        if self._ids is None or self._ids[0] != demo_id or len(self._ids[1]) < n:
            self._ids = (demo_id, repeated(demo_id, n))
        return self._ids[1].slice(0, n)

    def add_event(self, frame: int, kind: str, **fields: Any) -> None:
        """One event; ``fields`` are columns of ``schemas.ingest.EVENTS`` (others null)."""
        unknown = fields.keys() - _EVENT_FIELD_SET
        if unknown:
            raise TypeError(f"unknown event fields {sorted(unknown)}")
        self._events.append((frame, kind, fields))
        self._event_keys.append(self.event_key)

    def add_event_block(self, keys: np.ndarray, columns: dict[str, Any]) -> None:
        """Many events at once: ``columns`` holds ``frame``, ``kind`` and any event fields
        of len(keys) rows (numeric: arrays or ``eventtable.Nullable``; text:
        ``eventtable.Coded``); ``keys`` order them among all."""
        if len(keys):
            self._event_blocks.append((np.asarray(keys, np.int64), columns))

    def set_configstring(self, frame: int, index: int, value: str) -> int:
        """Record a configstring value; returns its row (``frame`` may be fixed later)."""
        self.configstrings[index] = value
        self._cs["frame"].append(frame)
        self._cs["index"].append(index)
        self._cs["value"].append(value)
        return self._cs_flushed + len(self._cs["frame"]) - 1

    def set_configstring_rows(self, frames: np.ndarray | Sequence[int],
                              indices: np.ndarray | Sequence[int], values: Sequence[str]) -> None:
        """Many configstring values at once, in arrival order (the last one of an index wins)."""
        frames, indices = np.asarray(frames, np.int64), np.asarray(indices, np.int64)
        if not len(indices):
            return
        cs = self.configstrings
        last, at = np.unique(indices[::-1], return_index=True)  # each index's last value
        for index, k in zip(last.tolist(), (len(indices) - 1 - at).tolist()):
            cs[index] = values[k]
        self._flush_cs()
        self._cs_blocks.append((frames, indices, list(values)))
        self._cs_flushed += len(indices)

    def _flush_cs(self) -> None:
        cs = self._cs
        if cs["frame"]:
            self._cs_blocks.append((np.asarray(cs["frame"], np.int64), np.asarray(cs["index"], np.int64),
                                    cs["value"]))
            self._cs_flushed += len(cs["frame"])
            self._cs = {"frame": [], "index": [], "value": []}

    def set_configstring_frame(self, rows: Sequence[int], frame: int) -> None:
        """Set the frame from which the values of ``rows`` (rows set one at a time) hold."""
        for row in rows:
            self._cs["frame"][row - self._cs_flushed] = frame

    def add_error(self, offset: int, message: str) -> None:
        self.errors.append((offset, message))

    @property
    def n_frames(self) -> int:
        """Distinct server frames (a .mvd2 has one row per player per frame)."""
        return n_distinct(self._frame_columns()[2])

    @property
    def n_invalid(self) -> int:
        _, _, frame, valid, _ = self._frame_columns()
        return n_distinct(frame[~valid])

    # ---- building -----------------------------------------------------

    def model_names(self) -> tuple[np.ndarray, pa.Array]:
        """CS_MODELS names as a dictionary: (entry of each name table row, ``tablekernels.
        model_slot``: -1 where none is set, 0 always; the names that are set)."""
        names = [None] + self.configstrings[CS_MODELS + 1:CS_MODELS + MAX_MODELS]
        if self._model_table is None or self._model_table[0] != names:
            present = [i for i, v in enumerate(names) if v is not None]
            slot = np.full(len(names), -1, np.int32)
            slot[present] = np.arange(len(present), dtype=np.int32)
            self._model_table = (names, slot, pa.array([names[i] for i in present], pa.string()))
        return self._model_table[1], self._model_table[2]

    def map_name(self) -> str | None:
        bsp = self.configstrings[CS_MODELS + 1]
        if not bsp:
            return None
        name = bsp.rsplit("/", 1)[-1]
        return name[:-4] if name.lower().endswith(".bsp") else name

    def frames_table(self, demo_id: str) -> pa.Table:
        client, pov, frame, valid, st = self._frame_columns()
        n = len(frame)
        frame = frame.astype(np.int32)
        t0 = frame.min() if n else 0
        ints16, floats = pooled((3, n), np.int16), pooled((9, n), np.float32)
        stats, vitals = pooled((n, MAX_STATS), np.int16), pooled((4, n), np.int16)
        gun, gun_valid = pooled(n, np.int32), pooled((n + 7) // 8, np.uint8)
        slots, names = self.model_names()
        missing = split_players(st, slots, ints16, floats, stats, vitals, gun, gun_valid)
        cols: dict[str, Any] = {
            "demo_id": self._demo_ids(demo_id, n),
            "client": client.astype(np.int16),
            "pov": pov,
            "frame": frame,
            "time_s": (frame - t0) * FRAME_TIME_S,
            "valid": valid,
        }
        for k, name in enumerate(("origin_x", "origin_y", "origin_z", "velocity_x", "velocity_y",
                                  "velocity_z", "pitch", "yaw", "roll")):
            cols[name] = floats[k]
        for k, name in enumerate(("pm_type", "pm_flags", "gunindex")):
            cols[name] = ints16[k]
        cols["weapon"] = dictionary_column(gun, gun_valid, missing, names)
        for k, name in enumerate(("health", "armor", "ammo", "frags")):
            cols[name] = vitals[k]
        cols["stats"] = pa.FixedSizeListArray.from_arrays(pa.array(stats.reshape(-1)), MAX_STATS)
        self._patch_frame_columns(cols)
        return table(cols, S.FRAMES)

    def _patch_frame_columns(self, cols: dict[str, Any]) -> None:
        """Hook: replace frame columns (before the table is built)."""

    def entities_table(self, demo_id: str, *, every_row: bool = False) -> pa.Table:
        """The ``entities`` table: its changes (``changes.py``), or with ``every_row`` one
        row per entity per frame (as ``stages.demo.expand_entities`` makes of them)."""
        frame, number, states, state, fresh = self._entity_columns()
        if every_row:
            src, removed, out_frame = np.arange(len(frame), dtype=np.int32), np.zeros(len(frame), bool), frame
        else:
            src, removed, out_frame = self._entity_rows()
        n = len(src)
        ints16, ints32, ints64 = pooled((4, n), np.int16), pooled((2, n), np.int32), \
            pooled((3, n), np.int64)
        floats, model = pooled((6, n), np.float32), pooled(n, np.int32)
        model_valid = pooled((n + 7) // 8, np.uint8)
        out_number = pooled(n, np.int16)
        slots, names = self.model_names()
        missing = split_entities(states, src, state, fresh, number, slots, out_number,
                                 ints16, ints32, ints64, floats, model, model_valid)
        cols: dict[str, Any] = {
            "demo_id": self._demo_ids(demo_id, n),
            "frame": out_frame.astype(np.int32),
            "number": out_number,
            "modelindex": ints16[0],
            "model": dictionary_column(model, model_valid, missing, names),
            "modelindex2": ints16[1],
            "anim_frame": ints32[0],
            "skin": ints64[0],
            "effects": ints64[1],
            "renderfx": ints64[2],
            "solid": ints32[1],
            "sound": ints16[2],
            "event": ints16[3],
            "removed": removed,
        }
        for k, name in enumerate(("origin_x", "origin_y", "origin_z", "angle_x", "angle_y",
                                  "angle_z")):
            cols[name] = floats[k]
        self._patch_entity_columns(cols, src)
        return table(cols, S.ENTITIES)

    def _entity_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``changes.change_rows`` of this demo (found once)."""
        if self._changes is None:
            frame, number, states, state, fresh = self._entity_columns()
            self._changes = change_rows(self._frame_columns()[2], frame, number, states, state,
                                        fresh, self._entity_pose(len(frame)))
        return self._changes

    def _entity_pose(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Hook: integers some entity rows' columns come from instead of their state (the
        patched ones): each of the n rows' row of them, -1 for none (empty: none)."""
        return np.zeros(0, np.int32), np.zeros((0, 0), np.int64)

    def _patch_entity_columns(self, cols: dict[str, Any], src: np.ndarray) -> None:
        """Hook: fix up the entity columns (numpy arrays) in place before the table is built;
        table row i is entity row ``src[i]``."""

    def events_table(self, demo_id: str) -> pa.Table:
        cols = events_columns(self._events, self._event_keys, self._event_blocks)
        cols["demo_id"] = self._demo_ids(demo_id, len(cols["frame"]))
        return table(cols, S.EVENTS)

    def configstrings_table(self, demo_id: str) -> pa.Table:
        self._flush_cs()
        blocks = self._cs_blocks or [(np.zeros(0, np.int64), np.zeros(0, np.int64), [])]
        frame, index, values = (blocks[0] if len(blocks) == 1 else
                                (np.concatenate([b[0] for b in blocks]),
                                 np.concatenate([b[1] for b in blocks]), [v for b in blocks for v in b[2]]))
        return table({"demo_id": self._demo_ids(demo_id, len(frame)), "frame": frame, "index": index,
                      "value": pa.array(values, pa.string())}, S.CONFIGSTRINGS)

    def errors_table(self, demo_id: str, path: str) -> pa.Table:
        if not self.errors:
            return _NO_ERRORS
        return table({"demo_id": pa.array([demo_id] * len(self.errors), pa.string()),
                       "path": pa.array([path] * len(self.errors), pa.string()),
                       "offset": pa.array([o for o, _ in self.errors], pa.int64()),
                       "message": pa.array([m for _, m in self.errors], pa.string())}, S.ERRORS)

    def demo_row(self, demo_id: str, path: str, **facts: Any) -> dict[str, Any]:
        """The ``demos`` row; ``facts`` supplies format, compressed, size_bytes, status, error."""
        client, _, frames, _, _ = self._frame_columns()
        game_dir = self.meta.get("game_dir")
        row = {
            "demo_id": demo_id, "path": path, "format": self.meta.get("format"),
            "compressed": None, "size_bytes": None, "protocol": self.meta.get("protocol"),
            "game_dir": (game_dir or "baseq2") if game_dir is not None else None,
            "map": self.map_name(), "map_title": self.configstrings[CS_NAME],
            "playernum": self.meta.get("playernum"),
            "frames": self.n_frames, "invalid_frames": self.n_invalid,
            "duration_s": float((frames.max() - frames.min()) * FRAME_TIME_S) if len(frames) else 0.0,
            "players": n_distinct(client), "status": None, "error": None,
        }
        row.update(facts)
        return row

    def to_tables(self, demo_id: str, path: str, **facts: Any) -> dict[str, pa.Table]:
        """All six ``schemas.ingest`` tables for this demo."""
        row = self.demo_row(demo_id, path, **facts)
        demos = pa.Table.from_struct_array(pa.array([row], _DEMO_ROW))  # (half the cost of 16 arrays)
        self._ids = (demo_id, repeated(demo_id, max(len(self._entity_rows()[0]),
                                                    len(self._frame_columns()[0]),
                                                    len(self._events) + sum(len(k) for k, _ in self._event_blocks),
                                                    self._cs_flushed + len(self._cs["frame"]))))
        return {
            "demos": demos,
            "frames": self.frames_table(demo_id),
            "entities": self.entities_table(demo_id),
            "events": self.events_table(demo_id),
            "configstrings": self.configstrings_table(demo_id),
            "errors": self.errors_table(demo_id, path),
        }
