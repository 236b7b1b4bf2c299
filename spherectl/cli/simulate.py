"""The ``spherectl simulate`` command: run a scenario, write its summary, trajectory, plots, animation and
interactive 3D replay (``replay.html``)."""

from __future__ import annotations

import math

from .. import simulation
from ..bounds import bound
from ..data import builtin_names
from ..exceptions import ParameterError
from .common import add_robot_arguments, path_argument, robot_from_arguments

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``simulate`` subcommand to the ``spherectl`` parser."""
    p = subparsers.add_parser(
        "simulate", help="run a simulation scenario (thesis 5.3) and write summary, trajectory, plots, animation",
        description="Run a built-in scenario or a scenario TOML file. Parameters: --preset/--params, then the "
                    "scenario's [parameters], then --set.")
    p.add_argument("scenario", metavar="NAME-or-FILE.toml", help=f"built-in: {', '.join(builtin_names('scenarios'))}; or a TOML file")
    add_robot_arguments(p)
    p.add_argument("--out", type=path_argument, required=True, metavar="DIR", help="output folder")
    p.add_argument("--no-animation", action="store_true", help="skip the GIF/MP4 animation")
    p.add_argument("--no-replay", action="store_true", help="skip the interactive 3D replay.html")
    p.add_argument("--fps", type=float, default=None, help="animation frame rate (default: the scenario's)")
    p.add_argument("--max-frames", type=int, default=None, metavar="N",
                   help="most frames an animation may have (default 400; checked before simulating)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run the scenario; exit status 0, or 1 when the run failed or a figure missed its reference."""
    scenario = simulation.load_scenario(args.scenario)
    if args.fps is not None:
        simulation.check_fps(args.fps, "--fps")
    max_frames = int(bound("frames")) if args.max_frames is None else args.max_frames
    if max_frames < 1:
        raise ParameterError(f"--max-frames {max_frames} must be at least 1")
    if not args.no_animation:
        frames = math.floor(scenario.duration * (args.fps or scenario.fps) + 1e-9) + 1
        if frames > max_frames:
            raise ParameterError(f"the animation of {scenario.duration:g} s at {args.fps or scenario.fps:g} "
                                 f"frames/s needs {frames} frames, more than --max-frames {max_frames}: raise "
                                 "--max-frames, lower --fps, or pass --no-animation")
    result = simulation.run_scenario(scenario, robot_from_arguments(args, assignments=False), assignments=args.assignments,
                          progress=not args.quiet)
    written = simulation.write_result(result, args.out, animation=not args.no_animation, fps=args.fps,
                                      max_frames=max_frames, replay=not args.no_replay)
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
