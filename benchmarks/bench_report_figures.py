"""Benchmark: the report's figure work (issue 19) against the routes it replaced, in one process (ratios).

    python benchmarks/bench_report_figures.py [--repeat 3] [--out benchmarks/results/report_figures.json]

On the thesis robot's LQR schedule and two of its verification runs (cruise_lean, speed_steps), each
case alternately, CPU seconds (``time.process_time``), the best of ``--repeat``:

- ``loop_margins``: python-control per frequency (``StateSpace.__call__``, ``stability_margins`` of
  ``control.frd``, ``disk_margins``; the route before) against :func:`spherectl.control.margins.loop_margins`
  (checked equal number for number first);
- page PNG encoding of the rendered figures: zlib level 9 (``optimize=True``, before) against level 8,
  with the bytes of each;
- the closed-loop GIF of the report (4 s at 8 frames/s, 70 dpi): the ground grid as one line per
  segment (before) against one polyline.

Prints each with its ratio and the load average before and after; written atomically.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from spherectl.fileio import atomic_write_json  # noqa: E402


def best(fn, repeat):
    times = []
    for _ in range(repeat):
        c = time.process_time()
        fn()
        times.append(time.process_time() - c)
    return min(times)


def alternate(cases: dict, repeat: int) -> dict:
    """The best CPU time of each case, the cases run in turn *repeat* times."""
    out = {k: math.inf for k in cases}
    for _ in range(repeat):
        for k, fn in cases.items():
            out[k] = min(out[k], best(fn, 1))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "report_figures.json")
    args = ap.parse_args()
    from PIL import Image

    import spherectl.simulation.animation as anim
    from spherectl.control.margins import loop_margins
    from spherectl.control.schedule import design_schedule
    from spherectl.control.scheduled_lqr import ScheduledLqr
    from spherectl.control.verification import plot_outcome, run_scenario_named
    from spherectl.model.params import preset
    from spherectl.model.sphere import simulation_model
    from spherectl.report import ReportSettings

    load0 = os.getloadavg()
    params, settings = preset("thesis"), ReportSettings()
    schedule = design_schedule(params, settings.lqr_design)
    controller = ScheduledLqr(schedule.table(), simulation_model())
    outcomes = {n: run_scenario_named(n, controller, params) for n in ("cruise_lean", "speed_steps")}
    result = {"load_before": list(load0)}

    ts = schedule.config.sample_time
    omega = np.logspace(-3, math.log10(0.999 * math.pi / ts), 1000)
    assert loop_margins(schedule) == loop_margins(schedule, omega=omega, route="python-control"), "margins differ from python-control's"
    m = alternate({"python_control": lambda: loop_margins(schedule, omega=omega, route="python-control"),
                   "batched": lambda: loop_margins(schedule)}, args.repeat)
    result["loop_margins_cpu_s"] = m
    print(f"loop_margins ({len(schedule.designs)} speeds x 2 loops): python-control {m['python_control']:.3f} s, "
          f"batched {m['batched']:.3f} s: {m['python_control'] / m['batched']:.1f}x (numbers equal)", flush=True)

    quantised = []
    for o in outcomes.values():
        fig = plot_outcome(o)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=100)
        buf.seek(0)
        quantised.append(Image.open(buf).convert("RGB").quantize(colors=128, method=Image.Quantize.MEDIANCUT))

    def encode(**kw):
        sizes = []
        for q in quantised:
            b = io.BytesIO()
            q.save(b, format="PNG", **kw)
            sizes.append(len(b.getvalue()))
        return sizes

    e = alternate({"level_9": lambda: encode(optimize=True), "level_8": lambda: encode(compress_level=8)}, args.repeat)
    size9, size8 = sum(encode(optimize=True)), sum(encode(compress_level=8))
    result["png_encode_cpu_s"] = e
    result["png_bytes"] = {"level_9": size9, "level_8": size8}
    print(f"PNG encoding of {len(quantised)} verification figures: level 9 {e['level_9'] * 1e3:.1f} ms, level 8 "
          f"{e['level_8'] * 1e3:.1f} ms: {e['level_9'] / e['level_8']:.2f}x; bytes {size9} -> {size8} "
          f"(+{100 * (size8 / size9 - 1):.1f} %)", flush=True)

    traj = outcomes["cruise_lean"].trajectories["cruise"]
    keep = traj.t <= settings.animation_seconds + 1e-9
    short = dataclasses.replace(traj, t=traj.t[keep], x=traj.x[keep], u=traj.u[keep], events=[])
    with tempfile.TemporaryDirectory() as tmp:
        def gif(one_line: bool):
            if one_line:
                return anim.animate(short, Path(tmp) / "a.gif", fps=settings.animation_fps, dpi=70)
            return _animate_per_segment(anim, short, Path(tmp) / "b.gif", settings.animation_fps)

        g = alternate({"per_segment": lambda: gif(False), "polyline": lambda: gif(True)}, max(1, args.repeat - 1))
    result["gif_cpu_s"] = g
    print(f"GIF ({len(anim.frame_states(short, settings.animation_fps)[0])} frames): grid one line per segment "
          f"{g['per_segment']:.2f} s, one polyline {g['polyline']:.2f} s: {g['per_segment'] / g['polyline']:.2f}x")
    result["load_after"] = list(os.getloadavg())
    print(f"load average before {load0[0]:.2f}, after {result['load_after'][0]:.2f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out, result, indent=1)


def _animate_per_segment(anim, trajectory, path, fps):
    """animate with the grid drawn as one Line3D per segment (the drawing before): its polyline's
    segments added one by one."""
    from mpl_toolkits.mplot3d.axes3d import Axes3D

    real_add_line, real_points = Axes3D.add_line, anim.ground_grid_points
    state = {}

    def points(grid, lo, hi):
        state["pts"] = real_points(grid, lo, hi)
        return np.full((1, 3), np.nan)

    def add_line(self, line, *a, **kw):
        pts = state.pop("pts", None)
        if pts is not None:
            for s in pts.reshape(-1, 3, 3):
                real_add_line(self, type(line)(*s[:2].T, color="0.8", lw=0.4))
        return real_add_line(self, line, *a, **kw)

    anim.ground_grid_points, Axes3D.add_line = points, add_line
    try:
        return anim.animate(trajectory, path, fps=fps, dpi=70)
    finally:
        anim.ground_grid_points, Axes3D.add_line = real_points, real_add_line


if __name__ == "__main__":
    main()
