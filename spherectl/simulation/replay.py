"""Interactive 3D replay of trajectories in a web page (plotly's 3D scene with animation frames).

The scene of :mod:`spherectl.simulation.scene` (shell meridians and parallels turning with the
shell, one meridian marked red, the axle, the pendulum rod and its centre of mass, the contact
trail and the heading arrow on the ground) drawn by plotly.js: play/pause and speed buttons
(0.25x to 2x real time), a time slider, and a free camera (drag to orbit, scroll to zoom). The view
follows the sphere: every frame is drawn relative to the shell centre's ground position (the
ground grid of spacing ``r`` and the trail move under it), so no layout change is needed while it
plays and the user's camera stays put; the slider shows the time.

:func:`replay_figure` builds the figure as a plain plotly dict (JSON-ready, numbers rounded to
1 mm; the frames carry only the coordinates); :func:`replay_html` renders it to an HTML fragment (``plotly.io.to_html``), and
:func:`write_replay` writes a self-contained ``replay.html`` with plotly.js embedded from the
installed ``plotly`` package (:func:`plotly_js`; gzip-packed by :func:`plotly_script`, unpacked in
the browser), so the page needs no network. When a figure is
drawn its ``div`` gets ``data-ready="1"`` (what a test waits for).
"""

from __future__ import annotations

import base64
import gzip
import hashlib
import json
import math
from pathlib import Path

import numpy as np

from ..exceptions import SimulationError
from ..fileio import atomic_write_bytes
from ..model.codegen import cache_folder
from .scene import scene_frames, shell_curves
from .trajectory import Trajectory

__all__ = ["REPLAY_MIME", "replay_figure", "replay_html", "plotly_js", "plotly_script", "write_replay", "figure_json"]

_CONFIG = {"displaylogo": False, "responsive": True}

REPLAY_MIME = "application/vnd.plotly.v1+json"
"""Media type of a plotly figure (JSON), as a report stage stores its replays."""

_SPEEDS = (0.25, 0.5, 1.0, 2.0)
_DIGITS = 3  # [m]: 1 mm


def _xyz(points, digits: int = _DIGITS) -> dict:
    """``{"x": [...], "y": [...], "z": [...]}`` of *points* ``(k, 3)``; a run of NaN rows breaks the
    line (one None, plotly's gap)."""
    pts = np.round(np.asarray(points, dtype=float), digits)
    bad = ~np.all(np.isfinite(pts), axis=1)
    keep = ~(bad & np.concatenate([[True], bad[:-1]]))  # one gap per run of NaN rows, none leading
    pts, bad = pts[keep], bad[keep]
    out = {}
    for i, axis in enumerate("xyz"):
        out[axis] = [None if b else (0.0 if v == 0 else float(v)) for v, b in zip(pts[:, i], bad)]
    return out


def _polyline(curves) -> np.ndarray:
    """Curves joined into one polyline with NaN rows between them (one plotly trace)."""
    gap = np.full((1, 3), np.nan)
    return np.concatenate([np.concatenate([c, gap]) for c in curves])[:-1]


def replay_figure(trajectory: Trajectory, *, title: str = "", max_frames: int = 150, fps: float = 12.0,
                  view_half_width: float | None = None) -> dict:
    """The replay of *trajectory* as a plotly figure dict (``data``, ``layout``, ``frames``).

    Parameters
    ----------
    trajectory : Trajectory
    title : str
        Shown above the scene.
    max_frames : int
        At most this many frames: the frame rate is lowered to ``(max_frames - 1) / duration`` for a
        long run (the page's size grows with the frames).
    fps : float
        Frame rate [1/s] of simulated time when that is below the cap; playback at 1x is real time.
    view_half_width : float, optional
        [m] half width of the view about the sphere; default ``2.5 r``.
    """
    if len(trajectory.t) < 2:
        raise SimulationError(f"cannot replay a trajectory of {len(trajectory.t)} sample(s); it needs at least 2")
    if not (isinstance(max_frames, int) and max_frames >= 2):
        raise SimulationError(f"max_frames = {max_frames!r} must be an integer >= 2")
    duration = float(trajectory.t[-1] - trajectory.t[0])
    rate = min(float(fps), (max_frames - 1) / duration) if duration > 0 else float(fps)
    scene = scene_frames(trajectory, rate)
    r = scene.radius
    half = view_half_width or 2.5 * r
    curves = shell_curves(r, points=25)
    origin = scene.centre * np.array([1.0, 1.0, 0.0])  # follow the centre's ground position
    n = len(scene.times)
    lines = np.arange(-math.ceil(half / r), math.ceil(half / r) + 1) * r

    def frame_data(k: int) -> list:
        o = origin[k]
        world = [c - o for c in scene.curves_at(k, curves)]
        # ground grid of spacing r, fixed in the world: it moves under the followed sphere
        gx = (np.floor(o[0] / r) * r - o[0]) + lines
        gy = (np.floor(o[1] / r) * r - o[1]) + lines
        grid = [np.array([[x, -half, 0], [x, half, 0]]) for x in gx if abs(x) <= half]
        grid += [np.array([[-half, y, 0], [half, y, 0]]) for y in gy if abs(y) <= half]
        trail = scene.contact[:k + 1] - o
        trail[np.max(np.abs(trail[:, :2]), axis=1) > half] = np.nan
        h = scene.heading[k]
        tip = scene.contact[k] - o + 1.6 * r * h
        side = 0.25 * r * np.array([-h[1], h[0], 0.0])
        arrow = np.array([scene.contact[k] - o, tip, tip - 0.35 * r * h + side, tip, tip - 0.35 * r * h - side])
        return [
            {"type": "scatter3d", "mode": "lines", **_xyz(_polyline(grid)), "name": "ground grid (spacing r)",
             "line": {"color": "#cccccc", "width": 1}, "hoverinfo": "skip"},
            {"type": "scatter3d", "mode": "lines", **_xyz(_polyline(world[1:])), "name": "shell",
             "line": {"color": "#1f77b4", "width": 2}, "opacity": 0.6, "hoverinfo": "skip"},
            {"type": "scatter3d", "mode": "lines", **_xyz(world[0]), "name": "marked meridian",
             "line": {"color": "#d62728", "width": 5}, "hoverinfo": "skip"},
            {"type": "scatter3d", "mode": "lines", **_xyz(scene.axle[k] - o), "name": "axle (shell y)",
             "line": {"color": "#111111", "width": 7}, "hoverinfo": "skip"},
            {"type": "scatter3d", "mode": "lines+markers", **_xyz(np.vstack([scene.pendulum[k] - o,
                                                                                scene.pendulum_com[k:k + 1] - o])),
             "name": "pendulum (rod, centre of mass)", "line": {"color": "#ff7f0e", "width": 9},
             "marker": {"size": [0, 0, 6], "color": "#ff7f0e"}, "hoverinfo": "skip"},
            {"type": "scatter3d", "mode": "lines", **_xyz(trail), "name": "contact trail",
             "line": {"color": "#9467bd", "width": 4}, "hoverinfo": "skip"},
            {"type": "scatter3d", "mode": "lines", **_xyz(arrow), "name": "heading",
             "line": {"color": "#2ca02c", "width": 7}, "hoverinfo": "skip"},
        ]

    first = frame_data(0)
    traces = list(range(len(first)))
    frames = [{"name": f"{k}", "traces": traces,
               "data": [{a: d[a] for a in "xyz"} for d in (first if k == 0 else frame_data(k))]} for k in range(n)]
    step_ms = 1000.0 / rate

    def play(speed: float) -> dict:
        return {"label": f"\u25b6 {speed:g}x", "method": "animate",
                "args": [None, {"frame": {"duration": step_ms / speed, "redraw": True}, "mode": "immediate",
                                "fromcurrent": True, "transition": {"duration": 0}}]}

    pause = {"label": "\u275a\u275a pause", "method": "animate",
             "args": [[None], {"frame": {"duration": 0, "redraw": False}, "mode": "immediate",
                               "transition": {"duration": 0}}]}
    steps = [{"label": f"{t:.2f}", "method": "animate",
              "args": [[f"{k}"], {"frame": {"duration": 0, "redraw": True}, "mode": "immediate",
                                  "transition": {"duration": 0}}]}
             for k, t in enumerate(scene.times)]
    axis = {"range": [-half, half], "title": {"text": ""}, "showbackground": False, "zeroline": False,
            "showticklabels": False, "showgrid": False}
    layout = {
        "title": {"text": title, "font": {"size": 14}},
        "height": 560, "margin": {"l": 0, "r": 0, "t": 40, "b": 0},
        "showlegend": True, "legend": {"x": 0.0, "y": 1.0, "bgcolor": "rgba(255,255,255,0.7)"},
        "uirevision": "replay",
        "scene": {"xaxis": axis, "yaxis": axis, "zaxis": {**axis, "range": [-0.05 * half, 1.2 * half]},
                  "aspectmode": "manual", "aspectratio": {"x": 1, "y": 1, "z": 0.62},
                  "camera": {"eye": {"x": 0.75, "y": -1.25, "z": 0.6}}},
        "updatemenus": [{"type": "buttons", "direction": "left", "showactive": True, "x": 0.0, "y": 0.0,
                         "xanchor": "left", "yanchor": "top", "pad": {"t": 10, "r": 10},
                         "buttons": [play(s) for s in _SPEEDS] + [pause]}],
        "sliders": [{"active": 0, "x": 0.0, "y": -0.06, "len": 1.0, "pad": {"t": 40},
                     "currentvalue": {"prefix": "t = ", "suffix": " s", "font": {"size": 12}}, "transition": {"duration": 0},
                     "steps": steps}],
    }
    return {"data": first, "layout": layout, "frames": frames,
            "meta": {"spherectl_replay": {"fps": rate, "frames": n, "duration_s": float(scene.times[-1])}}}


def plotly_js() -> str:
    """plotly.js, minified, from the installed ``plotly`` package (embedded in a page once)."""
    from plotly.offline import get_plotlyjs  # heavy (plotly): only where a page is written

    return get_plotlyjs()


def plotly_script() -> str:
    """plotly.js for a page's head, gzip-compressed and base64-encoded (1.9 MB instead of 4.8 MB),
    unpacked in the browser by ``DecompressionStream`` and run as an inline script (no network, no
    library); ``window.plotlyReady`` is the promise of it, which :func:`replay_html`'s figures await."""
    packed = _packed_plotly_js()
    return (f'<script type="application/octet-stream" id="plotlyjs_gz">{packed}</script>'
            "<script>window.plotlyReady = (async () => {"
            "const raw = Uint8Array.from(atob(document.getElementById('plotlyjs_gz').textContent), c => c.charCodeAt(0));"
            "const code = await new Response(new Blob([raw]).stream().pipeThrough(new DecompressionStream('gzip'))).text();"
            "const s = document.createElement('script'); s.textContent = code; document.head.appendChild(s);"
            "return window.Plotly;})();</script>")


def _packed_plotly_js() -> str:
    """plotly.js gzip-compressed (level 9, no time stamp) and base64-encoded: the same bytes every time,
    so kept under :func:`~spherectl.model.codegen.cache_folder` by the SHA-256 of plotly.js (compressing
    it took 0.3 s of each report's page); computed again when the cached copy is missing or unreadable."""
    js = plotly_js().encode("utf-8")
    try:
        path = cache_folder() / f"plotly_{hashlib.sha256(js).hexdigest()[:24]}.js.gz.b64"
    except OSError:  # no cache folder can be made there: packed afresh, the same page
        path = None
    if path is not None:
        try:
            return path.read_text(encoding="ascii")
        except (OSError, UnicodeDecodeError):
            pass
    packed = base64.b64encode(gzip.compress(js, compresslevel=9, mtime=0)).decode("ascii")
    if path is not None:
        try:
            atomic_write_bytes(path, packed.encode("ascii"))
        except OSError:  # a read-only cache: the page is the same, only slower
            pass
    return packed


def replay_html(figure: dict | bytes, div_id: str, *, height: int = 600) -> str:
    """An HTML fragment (a ``div`` and its scripts) drawing *figure* (from :func:`replay_figure`, or any
    plotly figure dict, or its JSON bytes); the page must load plotly.js before it (:func:`plotly_js`,
    or :func:`plotly_script`, whose promise ``window.plotlyReady`` it awaits).

    The figure travels gzip-compressed and base64-encoded (a replay's coordinates shrink about
    fourfold) and is unpacked in the browser by its own ``DecompressionStream`` (no network, no
    library), then drawn with ``Plotly.newPlot`` and its frames added with ``Plotly.addFrames``."""
    data = figure if isinstance(figure, bytes) else figure_json(figure)
    if isinstance(figure, bytes) and height == 600:  # a stored figure: its own height when it names one
        height = int(json.loads(figure).get("layout", {}).get("height", 600))
    packed = base64.b64encode(gzip.compress(data, compresslevel=6, mtime=0)).decode("ascii")
    return (f'<div id="{div_id}" class="plotly-graph-div" style="height:{height}px;width:100%"></div>'
            f'<script type="application/octet-stream" id="{div_id}_data">{packed}</script>'
            "<script>(async () => {"
            f"const id = '{div_id}';"
            "const raw = Uint8Array.from(atob(document.getElementById(id + '_data').textContent), c => c.charCodeAt(0));"
            "const text = await new Response(new Blob([raw]).stream().pipeThrough(new DecompressionStream('gzip'))).text();"
            "const fig = JSON.parse(text);"
            "await window.plotlyReady;"
            f"await Plotly.newPlot(id, fig.data, fig.layout, {json.dumps(_CONFIG)});"
            "if (fig.frames) { await Plotly.addFrames(id, fig.frames); }"
            "document.getElementById(id).dataset.ready = '1';"
            "})();</script>")


def write_replay(trajectory: Trajectory, path, *, title: str = "", **options) -> Path:
    """Write a self-contained ``replay.html`` of *trajectory* (plotly.js embedded; opens from the file
    with no network); *options* go to :func:`replay_figure`. Returns the path."""
    figure = replay_figure(trajectory, title=title, **options)
    page = ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>spherectl replay</title>"
            f"{plotly_script()}</head><body style='margin:0;font-family:sans-serif'>"
            f"{replay_html(figure, 'replay')}</body></html>")
    path = Path(path)
    atomic_write_bytes(path, page.encode("utf-8"))
    return path


def figure_json(figure: dict) -> bytes:
    """*figure* as compact JSON bytes (how a report stage stores it)."""
    return json.dumps(figure, separators=(",", ":"), allow_nan=False).encode("utf-8")
