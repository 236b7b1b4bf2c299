"""The ``spherectl`` command: the parser of every subcommand, and the one place errors become exit statuses.

Every subcommand that uses a robot takes ``--preset NAME``, ``--params FILE.toml`` and any
number of ``--set field=value`` (vector fields as ``--set pendulum_inertia=0.05,0.05,0.05``),
applied in that order (:func:`spherectl.model.params.robot_from_sources`).

Exit status (:data:`EXIT_STATUSES`): 0 success; 1 a result that failed its criteria (see each
command; ``report`` only with ``--strict``); 2 bad input, reported as one line naming the field,
the value and what is allowed, never a traceback; 3 an environment failure (an output folder that
cannot be created or written, a full disk, no permission), also one line.

Before a subcommand does any work, its ``--out`` folder (``model``'s ``--export``) is created and tried with a write
(:func:`spherectl.fileio.check_out_dir`) and, except for ``batch`` (whose study run locks it
itself), locked (:class:`spherectl.fileio.DirLock`), so two runs never write into one folder.
A folder this command created is removed again when the command fails (bad input, an environment
failure, Ctrl-C or SIGTERM) and left it empty. SIGTERM unwinds like Ctrl-C (exit status 143), so
temporary files are removed and worker pools shut down.
"""

from __future__ import annotations

import argparse
import re
import signal
import sys
from pathlib import Path

from .._version import __version__
from ..exceptions import CompilerNotFoundError, EnvironmentFailure, ModelSpecError, ParameterError, SimulationError
from ..fileio import DirLock, check_out_dir
from ..threads import prefer_one_blas_thread
from . import batch, check, design, export, identify, mobility, model, params, report, simulate, sweep

__all__ = ["main", "build_parser", "COMMANDS", "EXIT_STATUSES", "OneLineParser", "join_negative_values"]

COMMANDS = (check, params, model, sweep, simulate, mobility, batch, design, export, report, identify)
"""The subcommand modules, each with ``register(subparsers)`` (which adds its parser and sets
``func``, a callable taking the parsed arguments and returning the exit status)."""

EXIT_STATUSES = {0: "success", 1: "a result failed its criteria (report: only with --strict)",
                 2: "bad input (one line naming the field, the value and what is allowed)",
                 3: "environment failure (output folder not creatable or writable, disk full, permissions)",
                 130: "interrupted (Ctrl-C); 143: terminated (SIGTERM); finished files are complete, rerun to resume"}
"""The exit statuses of ``spherectl``, as its ``--help`` lists them."""

_LOCKS_ITSELF = ("batch",)
_OUT_OPTION = {"model": "export"}  # the option naming the output folder, where it is not --out
_FILE_OUT = ("params",)  # --out names a file: its folder is checked, the file is written atomically
_NEGATIVE = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (``spherectl CMD: error: ...``) and exit status 2."""

    def error(self, message: str):  # noqa: D102 -- argparse's hook
        text = " ".join(message.split())
        self.exit(2, f"{self.prog}: error: {text} (see {self.prog} --help)\n")


def join_negative_values(argv: list[str]) -> list[str]:
    """``--speeds -5:5:11`` -> ``--speeds=-5:5:11``: a value that starts with a minus sign and a
    number after a long option is that option's value (argparse would read it as an option)."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        arg = argv[i]
        if (arg.startswith("--") and "=" not in arg and len(arg) > 2 and i + 1 < len(argv)
                and _NEGATIVE.match(argv[i + 1])):
            out.append(f"{arg}={argv[i + 1]}")
            i += 2
            continue
        out.append(arg)
        i += 1
    return out


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``spherectl`` command, with every subcommand."""
    epilog = "exit status: " + "; ".join(f"{k} {v}" for k, v in EXIT_STATUSES.items())
    parser = OneLineParser(
        prog="spherectl", description="spherectl: dynamics, stability analysis and control design of pendulum-driven spherical robots.",
        epilog=epilog)
    parser.add_argument("--version", action="version", version=f"spherectl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=OneLineParser)
    for command in COMMANDS:
        command.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``spherectl`` console command; returns the exit status."""
    prefer_one_blas_thread()  # before numpy loads: small products, often processes side by side (spherectl.threads)
    parser = build_parser()
    argv = join_negative_values(list(sys.argv[1:] if argv is None else argv))
    args = parser.parse_args(argv)
    dest = _OUT_OPTION.get(args.command, "out")
    flag = "--" + dest
    out = getattr(args, dest, None)
    created = out is not None and not Path(out).exists()
    status = 2
    previous = _catch_sigterm()
    try:
        if out is None:
            return args.func(args)
        if args.command in _FILE_OUT:
            if Path(out).is_dir():
                raise ParameterError(f"--out {str(out)!r} is a directory; give the path of the .toml file to write")
            if Path(out).exists() and not Path(out).is_file():
                raise ParameterError(f"--out {str(out)!r} exists and is not a regular file (a device, pipe or "
                                     "socket); give the path of the .toml file to write")
            created = not Path(out).parent.exists()
            out = Path(out).parent
            check_out_dir(out, error=ParameterError)
            status = args.func(args)
        elif args.command in _LOCKS_ITSELF:
            check_out_dir(out, what=flag, error=ParameterError)
            status = args.func(args)
        else:
            check_out_dir(out, what=flag, error=ParameterError)
            with DirLock(out, error=ParameterError, who=f"another spherectl {args.command}"):
                status = args.func(args)
        return status
    except (ParameterError, ModelSpecError, SimulationError, OSError, MemoryError, CompilerNotFoundError) as exc:
        if _SIGTERM_SEEN[0]:  # raised inside a solver (CVODES, IPOPT), which reported it as its own failure
            status = _say_terminated(args)
            return status
        if isinstance(exc, (ParameterError, ModelSpecError, SimulationError)):
            _say(args, exc)
            return 2
        _say(args, _environment_message(exc))
        status = 3
        return 3
    except _Terminated:
        status = _say_terminated(args)
        return status
    except KeyboardInterrupt:
        _say(args, "interrupted; run the same command again to resume (finished files are complete)")
        status = 130
        return 130
    finally:
        _restore_sigterm(previous)
        if created and status not in (0, 1):  # bad input, an environment failure, interrupted
            _remove_if_empty(Path(out))


class _Terminated(BaseException):
    """SIGTERM (``kill PID``, a job scheduler's stop) raised in the main thread, so that every
    ``finally`` runs: temporary files are removed and worker pools shut down, as for Ctrl-C."""


_SIGTERM_SEEN = [False]
"""Whether a SIGTERM arrived during this command: a solver that calls back into Python while it
integrates (CasADi's CVODES checks for signals) turns the raised :class:`_Terminated` into its own
failure ("rhs failed: KeyboardInterrupt"), which must still end the command as a termination."""


def _on_sigterm(signum, frame):
    _SIGTERM_SEEN[0] = True
    raise _Terminated()


def _say_terminated(args) -> int:
    _say(args, "terminated (SIGTERM); run the same command again to resume (finished files are complete)")
    return 143


def _catch_sigterm():
    _SIGTERM_SEEN[0] = False
    try:
        return signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread (main() called from a worker thread): leave it alone
        return None


def _restore_sigterm(previous) -> None:
    if previous is not None:
        signal.signal(signal.SIGTERM, previous)


def _say(args, message) -> None:
    text = " ".join(str(message).split())
    print(f"spherectl {args.command}: error: {text}", file=sys.stderr)


def _environment_message(exc: BaseException) -> str:
    if isinstance(exc, MemoryError):
        return "out of memory; make the grid or the run smaller"
    if isinstance(exc, EnvironmentFailure) or not isinstance(exc, OSError) or exc.strerror is None:
        return f"environment failure: {exc}"
    where = f" ({exc.filename})" if exc.filename else ""
    return f"environment failure: {exc.strerror}{where}"


def _remove_if_empty(path: Path) -> None:
    try:
        path.rmdir()
    except OSError:
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
