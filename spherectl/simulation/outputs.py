"""The files of a scenario run: summary, trajectory (CSV, NPZ), plots and animation."""

from __future__ import annotations

from pathlib import Path

from ..fileio import atomic_write_json
from .animation import animate
from .replay import write_replay
from .scenarios import ScenarioResult

__all__ = ["write_result"]


def write_result(result: ScenarioResult, out_dir, *, animation: bool = True, fps: float | None = None,
                 max_frames: int = 400, replay: bool = True) -> list[Path]:
    """Write ``summary.json``, ``trajectory.csv``, ``trajectory.npz``, ``time_histories.png``,
    ``path.png``, ``energy.png``, (with *animation*) ``animation.gif`` and (with *replay*) the
    interactive 3D ``replay.html`` (:func:`~spherectl.simulation.replay.write_replay`, self-contained)
    into *out_dir*."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = result.trajectory
    summary = atomic_write_json(out / "summary.json", result.summary(), indent=2, default=str)
    written = [summary, t.to_csv(out / "trajectory.csv"), t.to_npz(out / "trajectory.npz")]
    if len(t.t) >= 2:
        written += [t.plot_time_histories(out / "time_histories.png"), t.plot_path(out / "path.png"),
                    t.plot_energy(out / "energy.png")]
        if animation:
            written += animate(t, out / "animation.gif", fps=fps or result.scenario.fps, max_frames=max_frames)
        if replay:
            written.append(write_replay(t, out / "replay.html", title=f"{result.scenario.name}: {result.scenario.title}"))
    return written
