"""``spherectl export c FILE.toml --out DIR``: a controller design as a C99 library for the robot's microcontroller.

``spherectl export c FILE.toml [--preset NAME] [--params FILE] [--set FIELD=VALUE ...] --out DIR
[--prefix NAME] [--build]`` designs the controller of an LQR or linear-MPC design file as
``spherectl design`` does and writes it as C (:func:`spherectl.export.exporter.export_c`): the
header ``DIR/include/<prefix>.h`` (the API, units and signs), the sources, a ``Makefile`` and a
``CMakeLists.txt``, ``design.json`` and ``export.json``. FILE is a path or a built-in design name
(``lqr_cruise``, ``mpc_cruise``). ``--build`` also runs ``make -C DIR`` (double precision, warnings as
errors) and prints the size of the library.

Exit status 0 when written (and built), 2 for bad input (a design that cannot be exported, a
prefix that is not a C identifier), 1 when ``--build`` fails to compile, 3 when ``--build`` finds
no ``make`` or C compiler (an environment failure).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .. import export
from .common import add_robot_arguments, design_file, path_argument, robot_from_arguments

__all__ = ["register", "run_c"]


def register(subparsers) -> None:
    """Add the ``export`` group with its target ``c``."""
    p = subparsers.add_parser("export", help="export a controller design as embedded code")
    targets = p.add_subparsers(dest="target", required=True, metavar="TARGET")
    p = targets.add_parser("c", help="a C99 library (static memory, libm only) of an LQR or linear-MPC design")
    p.add_argument("design_file", metavar="FILE.toml",
                   help="design file or built-in design name (e.g. controllers/lqr_cruise.toml, mpc_cruise)")
    add_robot_arguments(p)
    p.add_argument("--out", type=path_argument, required=True, metavar="DIR", help="output folder")
    p.add_argument("--prefix", default=None, metavar="NAME",
                   help="C prefix of every symbol (default: the design's name, e.g. lqr_cruise)")
    p.add_argument("--build", action="store_true", help="also run make -C DIR and print the library's size")
    p.set_defaults(func=run_c)


def run_c(args: argparse.Namespace) -> int:
    """Run ``spherectl export c`` for parsed *args*; returns the exit status."""
    params = robot_from_arguments(args)
    result = export.export_c(design_file(args.design_file), params, args.out, prefix=args.prefix)
    m = result.manifest
    what = ("gain-scheduled LQR" if result.kind == "lqr"
            else f"linear MPC, horizon {m['horizon']}, constraint tail {m['constraint_tail']}")
    print(f"exported {m['design']} ({what}, {1.0 / m['sample_time']:g} Hz) as C: {result.header} and "
          f"{len(m['sources'])} sources, Makefile, CMakeLists.txt, design.json, export.json in {args.out}")
    if args.build:
        try:
            lib = export.build_library(args.out, precision="double", build="build")
        except RuntimeError as exc:  # the compiler's complaint (no compiler at all: CompilerNotFoundError, exit 3)
            print(f"spherectl export: build failed: {exc}")
            return 1
        sizes = export.object_sizes(sorted((Path(args.out) / "build").glob("*.o")))
        print(f"built {lib} (make, -std=c99 -Wall -Wextra -Werror): code and const data {sum(s.text for s in sizes)} "
              f"bytes, variables {sum(s.data + s.bss for s in sizes)} bytes (the state is the caller's)")
    return 0
