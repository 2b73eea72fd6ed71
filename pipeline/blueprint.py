"""Default layouts (blueprints) of recordings: views, containers, the time panel.

Builders only: :mod:`pipeline.recording` re-exports them, so a stage view imports
one module; a change of rerun's blueprint API touches this file.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import rerun.blueprint as rrb

TIME = "time"

ArrayLike = Any


def _f32(a: ArrayLike, width: int | None = None) -> np.ndarray:
    arr = np.ascontiguousarray(np.asarray(a, dtype=np.float32))
    return arr.reshape(-1, width) if width else arr


def trailing(seconds: float) -> rrb.VisibleTimeRange:
    """Show the last ``seconds`` of ``time`` up to the cursor (a moving trail)."""
    return rrb.VisibleTimeRange(TIME, start=rrb.TimeRangeBoundary.cursor_relative(seconds=-seconds),
                                end=rrb.TimeRangeBoundary.cursor_relative())


def view_3d(origin: str, name: str | None = None, *, contents: Sequence[str] | None = None,
            trail_s: float | None = None, eye: tuple[ArrayLike, ArrayLike] | None = None) -> rrb.View:
    """A 3D view; ``eye`` = (camera position, look target) in world units."""
    kw: dict[str, Any] = {"origin": origin, "name": name}
    if contents is not None:
        kw["contents"] = list(contents)
    if trail_s is not None:
        kw["time_ranges"] = [trailing(trail_s)]
    if eye is not None:
        kw["eye_controls"] = rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=_f32(eye[0]),
                                              look_target=_f32(eye[1]), eye_up=[0, 0, 1])
    return rrb.Spatial3DView(**kw)


def view_series(origin: str, name: str | None = None, *, contents: Sequence[str] | None = None,
                legend: bool = False, span_s: tuple[float, float] | None = None) -> rrb.View:
    """A time-series plot of every Scalars entity under ``origin``.

    ``span_s`` fixes the x range to these seconds of ``time`` (e.g. the whole
    demo) instead of a window around the cursor; the legend is off by default
    (it hides the curves; hovering names them).
    """
    kw: dict[str, Any] = {"origin": origin, "name": name,
                          "plot_legend": rrb.PlotLegend(visible=legend)}
    if contents is not None:
        kw["contents"] = list(contents)
    if span_s is not None:
        lo, hi = (rrb.TimeRangeBoundary.absolute(seconds=float(v)) for v in span_s)
        kw["axis_x"] = rrb.TimeAxis(view_range=rrb.TimeRange(start=lo, end=hi))
    return rrb.TimeSeriesView(**kw)


def view_text(origin: str, name: str | None = None) -> rrb.View:
    return rrb.TextLogView(origin=origin, name=name)


def view_graph(origin: str, name: str | None = None) -> rrb.View:
    return rrb.GraphView(origin=origin, name=name)


def view_bars(origin: str, name: str | None = None, *, legend: bool = True) -> rrb.View:
    return rrb.BarChartView(origin=origin, name=name, plot_legend=rrb.PlotLegend(visible=legend))


def view_doc(origin: str, name: str | None = None) -> rrb.View:
    return rrb.TextDocumentView(origin=origin, name=name)


def row(*parts: Any, shares: Sequence[float] | None = None, name: str | None = None) -> rrb.Container:
    return rrb.Horizontal(*parts, column_shares=shares, name=name)


def column(*parts: Any, shares: Sequence[float] | None = None,
           name: str | None = None) -> rrb.Container:
    return rrb.Vertical(*parts, row_shares=shares, name=name)


def tabs(*parts: Any, name: str | None = None, active: int | None = None) -> rrb.Container:
    return rrb.Tabs(*parts, name=name, active_tab=active)


def grid(*parts: Any, columns: int | None = None, name: str | None = None) -> rrb.Container:
    return rrb.Grid(*parts, grid_columns=columns, name=name)


def layout(root: Any, *, timeline: str | None = TIME) -> rrb.Blueprint:
    """The recording's blueprint: ``root`` fills the viewport, side panels folded.

    The time panel opens on ``timeline``; ``timeline=None`` hides it
    (recordings without time). The play state is not part of a saved
    blueprint since rerun 0.46 (only a live viewer takes it), so a file opens
    as the viewer chooses. Not ``collapsed``: rerun 0.41's collapsed time bar
    panicked on some recordings (time_axis.rs:81).
    """
    if timeline is None:
        time_panel = rrb.TimePanel(state="hidden")
    else:
        time_panel = rrb.TimePanel(state="expanded", timeline=timeline)
    return rrb.Blueprint(root, rrb.BlueprintPanel(state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"), time_panel, auto_views=False)


def ui_radius(points: float) -> float:
    """A radius in screen points instead of world units (rerun: negative radii),
    so markers stay visible however far the camera is."""
    return -abs(points)


def eye_over(positions: ArrayLike, *, elevation: float = 1.1) -> tuple[np.ndarray, np.ndarray]:
    """A camera above and beside the bounding box of ``positions``, looking at its centre."""
    p = _f32(positions, 3)
    p = p[np.isfinite(p).all(axis=1)]
    if not len(p):
        return np.array([500.0, -500.0, 500.0]), np.zeros(3)
    lo, hi = p.min(axis=0), p.max(axis=0)
    centre = (lo + hi) / 2
    extent = float(max(np.linalg.norm(hi - lo), 64.0))
    offset = np.array([-0.25, -0.4, 0.8 * elevation]) * extent
    return centre + offset, centre
