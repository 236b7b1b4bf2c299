"""The ``spherectl simulate`` command: run a scenario, write its summary, trajectory, plots, animation."""

from __future__ import annotations

import copy
import json
import os
from pathlib import Path

from .scenarios import BUILTIN, ScenarioResult, load_scenario, run_scenario

__all__ = ["register", "write_result"]


def register(subparsers) -> None:
    """Add the ``simulate`` subcommand to the ``spherectl`` parser."""
    from .cli import add_robot_arguments

    p = subparsers.add_parser(
        "simulate", help="run a simulation scenario (thesis 5.3) and write summary, trajectory, plots, animation",
        description="Run a built-in scenario or a scenario TOML file. Parameters: --preset/--params, then the "
                    "scenario's [parameters], then --set.")
    p.add_argument("scenario", metavar="NAME-or-FILE.toml", help=f"built-in: {', '.join(BUILTIN)}; or a TOML file")
    add_robot_arguments(p)
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--no-animation", action="store_true", help="skip the GIF/MP4 animation")
    p.add_argument("--fps", type=float, default=None, help="animation frame rate (default: the scenario's)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_simulate)


def _cmd_simulate(args) -> int:
    from .cli import robot_from_arguments

    scenario = load_scenario(args.scenario)
    base_args = copy.copy(args)
    base_args.assignments = []
    result = run_scenario(scenario, robot_from_arguments(base_args), assignments=args.assignments,
                          progress=not args.quiet)
    written = write_result(result, args.out, animation=not args.no_animation, fps=args.fps)
    t = result.trajectory
    print(f"{scenario.name}: {t.status} ({t.reason}); {t.t[-1]:.3f} s simulated in "
          f"{t.metadata['wall_seconds']:.3f} s")
    for f in result.figures:
        value = f"{f.value:.6g}" if isinstance(f.value, float) else str(f.value)
        ref = "" if f.reference is None else f"  (reference {f.reference}{'' if f.passed is None else ', ' + ('met' if f.passed else 'NOT met')})"
        print(f"  {f.name} = {value} {f.unit}{ref}")
    for path in written:
        print(f"wrote {path}")
    return 0 if t.status != "failed" and result.passed is not False else 1


def write_result(result: ScenarioResult, out_dir, *, animation: bool = True, fps: float | None = None) -> list[Path]:
    """Write ``summary.json``, ``trajectory.csv``, ``trajectory.npz``, ``time_histories.png``,
    ``path.png``, ``energy.png`` and (with *animation*) ``animation.gif`` into *out_dir*."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = result.trajectory
    summary = out / "summary.json"
    tmp = out / f".summary.json.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(result.summary(), indent=2, default=str))
    tmp.replace(summary)
    written = [summary, t.to_csv(out / "trajectory.csv"), t.to_npz(out / "trajectory.npz")]
    if len(t.t) >= 2:
        written += [t.plot_time_histories(out / "time_histories.png"), t.plot_path(out / "path.png"),
                    t.plot_energy(out / "energy.png")]
        if animation:
            from .animation import animate

            written += animate(t, out / "animation.gif", fps=fps or result.scenario.fps)
    return written
