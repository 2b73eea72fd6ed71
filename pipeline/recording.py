"""Rerun recordings of stage outputs: with :mod:`pipeline.blueprint`, all that imports ``rerun``.

The framework opens one :class:`Recording` per stage run
(``Recording.create(stage, path)``), hands it to the stage's ``log`` function
and calls :meth:`Recording.save`, which leaves ``<stage>.rrd`` in the stage's
version folder. Stage views (``stages/views``) only call the columnar helpers
and the blueprint builders below, so a change of rerun's API touches one file.

Data over time goes through ``send_columns`` on two timelines: ``frame``
(sequence, the demo's serverframe) and ``time`` (duration, seconds since the
demo's first frame), never through a per-row ``log`` loop.
"""

from __future__ import annotations

import colorsys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from .blueprint import TIME
from .blueprint import (  # noqa: F401 - the views' one import: recording and layout builders
    column, eye_over, grid, layout, row, tabs, trailing, ui_radius, view_3d, view_bars,
    view_doc, view_graph, view_series, view_text,
)

APP_ID = "q2imitate"
FRAME = "frame"
SUFFIX = ".rrd"

ArrayLike = Any


# ----------------------------------------------------------------------------- helpers

def part(value: object) -> str:
    """One entity-path part from any value (demo ids, map names, item names)."""
    return rr.escape_entity_path_part(str(value))


def short_id(demo_id: str, n: int = 8) -> str:
    """A readable prefix of a sha256 demo id, used in entity paths."""
    return str(demo_id)[:n]


def palette(ids: ArrayLike, saturation: float = 0.75, value: float = 0.95) -> np.ndarray:
    """Distinct RGB uint8 colours per integer id (golden-ratio hue walk)."""
    ids = np.asarray(ids, dtype=np.int64)
    uniq, inverse = np.unique(ids, return_inverse=True)
    table = np.array([colorsys.hsv_to_rgb((0.13 + 0.618034 * i) % 1.0, saturation, value)
                      for i in uniq], dtype=np.float64).reshape(-1, 3)
    return (table[inverse] * 255).round().astype(np.uint8)


# A perceptually ordered dark-blue -> green -> yellow ramp (viridis anchors).
_RAMP = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]],
                 dtype=np.float64)


def colormap(values: ArrayLike, vmin: float | None = None, vmax: float | None = None, *,
             low: float = 0.0) -> np.ndarray:
    """RGB uint8 colours for scalar ``values`` on a viridis-like ramp; NaN -> grey.

    ``low`` > 0 starts the ramp further up (the darkest purples vanish on the
    viewer's dark background when the values mark things that must be seen).
    """
    v = np.asarray(values, dtype=np.float64)
    lo = np.nanmin(v) if vmin is None and v.size and np.isfinite(v).any() else (vmin or 0.0)
    hi = np.nanmax(v) if vmax is None and v.size and np.isfinite(v).any() else (vmax or 1.0)
    t = np.clip((v - lo) / (hi - lo), 0.0, 1.0) if hi > lo else np.zeros_like(v)
    t = low + (1.0 - low) * t
    x = np.nan_to_num(t, nan=0.0) * (len(_RAMP) - 1)
    i = np.minimum(x.astype(np.int64), len(_RAMP) - 2)
    w = (x - i)[..., None]
    rgb = _RAMP[i] * (1 - w) + _RAMP[i + 1] * w
    rgb[~np.isfinite(v)] = 128
    return rgb.round().astype(np.uint8)


def downsample(n: int, limit: int) -> np.ndarray:
    """Evenly spaced indices keeping at most ``limit`` of ``n`` rows (order kept)."""
    if n <= limit:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, max(limit, 1)).round().astype(np.int64))


def _rows(frames: ArrayLike | None, times: ArrayLike | None) -> int:
    return len(frames) if frames is not None else len(times) if times is not None else 0


def _indexes(frames: ArrayLike | None, times: ArrayLike | None) -> list[rr.TimeColumn]:
    cols = []
    if frames is not None:
        cols.append(rr.TimeColumn(FRAME, sequence=np.asarray(frames, dtype=np.int64)))
    if times is not None:
        cols.append(rr.TimeColumn(TIME, duration=np.asarray(times, dtype=np.float64)))
    if not cols:
        raise ValueError("time-varying data needs frames or times")
    return cols


def _f32(a: ArrayLike, width: int | None = None) -> np.ndarray:
    arr = np.ascontiguousarray(np.asarray(a, dtype=np.float32))
    return arr.reshape(-1, width) if width else arr


# ----------------------------------------------------------------------------- recording

class Recording:
    """One stage's Rerun recording, streamed to ``<stage>.rrd``.

    Data streams into ``<stage>.rrd.part`` while the stage logs; :meth:`save`
    flushes it and renames it into place, so a crashed ``log`` never leaves a
    half-written ``.rrd`` that looks complete. Limits on how much goes in live
    in the views' arguments; this class only transports.
    """

    def __init__(self, stream: rr.RecordingStream, path: Path, stage: str) -> None:
        self.stream = stream
        self.path = path
        self.stage = stage
        self._blueprint: rrb.Blueprint | None = None
        self._open = True

    @classmethod
    def create(cls, stage: str, path: str | Path, *, recording_id: str | None = None) -> Recording:
        """Open a recording for ``stage`` at ``path`` (a ``.rrd`` file or a folder).

        The recording id is derived from the stage and its folder name (the
        version), so re-logging the same version replaces rather than merges.
        """
        path = Path(path)
        if path.suffix != SUFFIX:
            path = path / f"{stage}{SUFFIX}"
        path.parent.mkdir(parents=True, exist_ok=True)
        rid = recording_id or f"{stage}@{path.parent.name}"
        stream = rr.RecordingStream(APP_ID, recording_id=rid, send_properties=True)
        stream.save(path.with_name(path.name + ".part"))
        stream.send_recording_name(stage)
        stream.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # Quake is z-up
        return cls(stream, path, stage)

    # -- lifecycle
    def set_blueprint(self, blueprint: rrb.Blueprint) -> None:
        """Make ``blueprint`` the recording's default layout (sent on save)."""
        self._blueprint = blueprint

    def save(self) -> Path:
        """Flush, close and move the recording to its final path; returns it."""
        if self._open:
            if self._blueprint is not None:
                self.stream.send_blueprint(self._blueprint, make_active=True, make_default=True)
            self.stream.flush()
            self.stream.disconnect()
            self._open = False
            self.path.with_name(self.path.name + ".part").replace(self.path)
        return self.path

    def close(self) -> None:
        """Drop an unsaved recording (its partial file is removed)."""
        if self._open:
            self.stream.disconnect()
            self._open = False
            self.path.with_name(self.path.name + ".part").unlink(missing_ok=True)

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, exc_type: object, *_: object) -> None:
        if exc_type is None:
            self.save()
        else:
            self.close()

    # -- columnar, time-varying
    def points(self, entity: str, positions: ArrayLike, *, frames: ArrayLike | None = None,
               times: ArrayLike | None = None, lengths: ArrayLike | None = None,
               colors: ArrayLike | None = None, radii: ArrayLike | float | None = None,
               labels: Sequence[str] | None = None) -> None:
        """3D points, one per row of ``frames``/``times`` or ``lengths[i]`` per row."""
        if not _rows(frames, times):
            return  # an empty chunk makes rerun 0.41's time panel panic
        pos = _f32(positions, 3)
        n = len(pos)
        kw: dict[str, Any] = {"positions": pos}
        if colors is not None:
            kw["colors"] = np.asarray(colors)
        if radii is not None:
            kw["radii"] = np.broadcast_to(np.asarray(radii, np.float32), (n,)).copy()
        if labels is not None:
            kw["labels"] = list(labels)
        cols = rr.Points3D.columns(**kw)
        if lengths is not None:
            cols = cols.partition(np.asarray(lengths, dtype=np.int64))
        self.stream.send_columns(entity, indexes=_indexes(frames, times), columns=cols)

    def point_style(self, entity: str, *, color: ArrayLike | None = None,
                    radius: float | None = None) -> None:
        """One colour and radius for every point ``points`` sends to ``entity``, at any
        time: logged once, static, instead of a value per point (a fifth of a point's
        bytes each, for the recording to build and encode)."""
        kw: dict[str, Any] = {}
        if color is not None:
            kw["colors"] = [np.asarray(color)]
        if radius is not None:
            kw["radii"] = [float(radius)]
        if kw:
            self.stream.log(entity, rr.Points3D.from_fields(**kw), static=True)

    def arrows(self, entity: str, origins: ArrayLike, vectors: ArrayLike, *,
               frames: ArrayLike | None = None, times: ArrayLike | None = None,
               colors: ArrayLike | None = None) -> None:
        """One 3D arrow per time row (e.g. a velocity or a learned force)."""
        if not _rows(frames, times):
            return
        kw: dict[str, Any] = {"origins": _f32(origins, 3), "vectors": _f32(vectors, 3)}
        if colors is not None:
            kw["colors"] = np.asarray(colors)
        self.stream.send_columns(entity, indexes=_indexes(frames, times),
                                 columns=rr.Arrows3D.columns(**kw))

    def scalars(self, entity: str, values: ArrayLike, *, frames: ArrayLike | None = None,
                times: ArrayLike | None = None, name: str | None = None,
                color: ArrayLike | None = None, points: bool = False,
                marker_size: float | None = None) -> None:
        """A time series; NaN values are dropped (a gap, not a zero).

        ``points`` draws dots (of ``marker_size``) instead of a line."""
        v = np.asarray(values, dtype=np.float64)
        keep = np.isfinite(v)
        f = None if frames is None else np.asarray(frames)[keep]
        t = None if times is None else np.asarray(times)[keep]
        if not keep.any():
            return
        style = rr.SeriesPoints if points else rr.SeriesLines
        kw: dict[str, Any] = {}
        if name is not None:
            kw["names"] = [name]
        if color is not None:
            kw["colors"] = [np.asarray(color)]
        if points and marker_size is not None:
            kw["marker_sizes"] = [float(marker_size)]
        if kw:
            self.stream.log(entity, style(**kw), static=True)
        self.stream.send_columns(entity, indexes=_indexes(f, t),
                                 columns=rr.Scalars.columns(scalars=v[keep]))

    def text_log(self, entity: str, texts: Sequence[str], *, frames: ArrayLike | None = None,
                 times: ArrayLike | None = None, levels: Sequence[str] | None = None) -> None:
        """Text log entries (pickups, obituaries) on the timelines."""
        if not _rows(frames, times):
            return
        kw: dict[str, Any] = {"text": list(texts)}
        if levels is not None:
            kw["level"] = list(levels)
        self.stream.send_columns(entity, indexes=_indexes(frames, times),
                                 columns=rr.TextLog.columns(**kw))

    # -- static
    def static_points(self, entity: str, positions: ArrayLike, *, colors: ArrayLike | None = None,
                      radii: ArrayLike | float | None = None,
                      labels: Sequence[str] | None = None, show_labels: bool | None = None) -> None:
        """A static 3D point cloud (prototypes, downsampled data)."""
        self.stream.log(entity, rr.Points3D(_f32(positions, 3), colors=colors, radii=radii,
                                            labels=labels, show_labels=show_labels), static=True)

    def static_strips(self, entity: str, strips: Sequence[ArrayLike], *,
                      colors: ArrayLike | None = None, radii: ArrayLike | float | None = None,
                      labels: Sequence[str] | None = None) -> None:
        """Static 3D line strips (whole trajectories, graph edges)."""
        self.stream.log(entity, rr.LineStrips3D([_f32(s, 3) for s in strips], colors=colors,
                                                radii=radii, labels=labels), static=True)

    def segments(self, entity: str, starts: ArrayLike, ends: ArrayLike, *,
                 colors: ArrayLike | None = None, radii: ArrayLike | float | None = None) -> None:
        """Static straight 3D segments ``starts[i] -> ends[i]`` (one strip each)."""
        strips = np.stack([_f32(starts, 3), _f32(ends, 3)], axis=1)
        self.stream.log(entity, rr.LineStrips3D(strips, colors=colors, radii=radii), static=True)

    def static_arrows(self, entity: str, origins: ArrayLike, vectors: ArrayLike, *,
                      colors: ArrayLike | None = None, radii: ArrayLike | float | None = None) -> None:
        """Static 3D arrows (a force field)."""
        self.stream.log(entity, rr.Arrows3D(origins=_f32(origins, 3), vectors=_f32(vectors, 3),
                                            colors=colors, radii=radii), static=True)

    def static_mesh(self, entity: str, vertices: ArrayLike, triangles: ArrayLike, *,
                    normals: ArrayLike | None = None, colors: ArrayLike | None = None,
                    front_only: bool = False) -> None:
        """A static triangle mesh (level geometry); ``normals``/``colors`` per vertex.

        ``front_only`` culls triangles seen from behind (counter-clockwise is the
        front): a level whose faces point inwards then shows its rooms through the
        roof and the outer walls (where the installed rerun has ``MeshFaceRendering``)."""
        kw: dict[str, Any] = {"vertex_positions": _f32(vertices, 3),
                              "triangle_indices": np.ascontiguousarray(np.asarray(triangles, np.uint32))}
        if normals is not None:
            kw["vertex_normals"] = _f32(normals, 3)
        if colors is not None:
            kw["vertex_colors"] = np.asarray(colors)
        if front_only and hasattr(rr.components, "MeshFaceRendering"):
            kw["face_rendering"] = rr.components.MeshFaceRendering.Front
        self.stream.log(entity, rr.Mesh3D(**kw), static=True)

    def graph(self, entity: str, node_ids: Sequence[str], src: Sequence[str], dst: Sequence[str], *,
              labels: Sequence[str] | None = None, colors: ArrayLike | None = None,
              radii: ArrayLike | None = None, positions: ArrayLike | None = None,
              directed: bool = True) -> None:
        """A node-link graph (GraphNodes + GraphEdges) for the graph view."""
        nodes = [str(n) for n in node_ids]
        self.stream.log(entity, rr.GraphNodes(nodes, labels=labels, colors=colors, radii=radii,
                                              positions=positions), static=True)
        edges = list(zip((str(s) for s in src), (str(d) for d in dst)))
        kind = rr.GraphType.Directed if directed else rr.GraphType.Undirected
        self.stream.log(entity, rr.GraphEdges(edges, graph_type=kind), static=True)

    def bars(self, entity: str, values: ArrayLike, *, color: ArrayLike | None = None) -> None:
        """A static bar chart of ``values`` (their order is the x axis)."""
        self.stream.log(entity, rr.BarChart(np.asarray(values, dtype=np.float64), color=color),
                        static=True)

    def bars_at(self, entity: str, x: ArrayLike, values: ArrayLike, *,
                color: ArrayLike | None = None) -> None:
        """A static bar chart with explicit x positions (bars of several entities interleave)."""
        self.stream.log(entity, rr.BarChart(np.asarray(values, dtype=np.float64), color=color,
                                            abscissa=np.asarray(x, dtype=np.float64)), static=True)

    def document(self, entity: str, text: str, *, markdown: bool = True) -> None:
        """A static text document (legend, summary table)."""
        media = rr.MediaType.MARKDOWN if markdown else rr.MediaType.TEXT
        self.stream.log(entity, rr.TextDocument(text, media_type=media), static=True)


# ----------------------------------------------------------------------------- reading back

def summary(rrd_path: str | Path) -> dict[str, dict[str, Any]]:
    """Per entity path of a saved recording: rows, instances per component, timelines.

    ``rows`` counts time points (static rows separately as ``static_rows``);
    ``instances[component]`` counts the values (e.g. points) over all rows.
    Used by tests and ``rrd`` checks; reads the file with rerun's chunk reader.
    """
    from rerun.chunk import RrdReader

    out: dict[str, dict[str, Any]] = {}
    for chunk in RrdReader(str(rrd_path)).stream():
        e = out.setdefault(chunk.entity_path, {"rows": 0, "static_rows": 0, "timelines": set(),
                                               "instances": {}})
        e["static_rows" if chunk.is_static else "rows"] += chunk.num_rows
        e["timelines"].update(chunk.timeline_names)
        batch = chunk.to_record_batch()
        for name, values in zip(batch.schema.names, batch.columns):
            if ":" in name and hasattr(values, "flatten"):
                e["instances"][name] = e["instances"].get(name, 0) + len(values.flatten())
    return out


# ----------------------------------------------------------------------------- importers

def import_path(path: str | Path, rrd_path: str | Path, application_id: str = APP_ID) -> None:
    """Load ``path`` (a file or a folder) with rerun's own importers into ``rrd_path``.

    What ``rerun PATH`` shows, saved instead: a LeRobot dataset folder becomes one
    recording per episode (rerun names them ``episode_<index>``).
    """
    rec = rr.RecordingStream(application_id)
    rec.save(str(rrd_path))
    rec.log_file_from_path(str(path))
    rec.flush()
    rec.disconnect()


def rows_by_recording(rrd_path: str | Path) -> dict[str, dict[str, int]]:
    """Per recording id of a saved file, the time points logged per entity path.

    Each store is opened through the file's manifest (``RrdReader.store``): streaming
    every store from the start of the file instead reads it once per store.
    """
    from rerun.chunk import RrdReader

    reader = RrdReader(str(rrd_path))
    out: dict[str, dict[str, int]] = {}
    for store in reader.recordings():
        rows = out.setdefault(store.recording_id, {})
        for chunk in reader.store(store=store).stream():
            if not chunk.is_static:
                rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return out
