"""Exceptions raised by spherectl; each subclasses the built-in a user would catch."""

from __future__ import annotations

import difflib

__all__ = ["ParameterError", "ModelSpecError", "SimulationError", "SteadyMotionError", "NotAnEquilibriumError",
           "ScenarioError", "StudyError", "CompilerNotFoundError", "EnvironmentFailure", "did_you_mean"]


class ParameterError(ValueError):
    """A robot parameter (or a parameter file) is missing, mistyped or out of range."""


class ModelSpecError(ValueError):
    """A model specification (chart, joint mode, errata switch) is not one that exists."""


class SimulationError(RuntimeError):
    """The integrator failed; the message says where and why."""


class SteadyMotionError(ParameterError):
    """The requested steady motion does not exist (or could not be found); the message says why."""


class NotAnEquilibriumError(ParameterError):
    """Steady rolling is not an equilibrium of the reduced state for these parameters."""


class ScenarioError(ParameterError):
    """A scenario file or name is wrong: the message names the key, the value and the fix."""


class StudyError(ParameterError):
    """A study file, or a study's output folder, is wrong: the message names the key and the fix."""


class EnvironmentFailure(OSError):
    """The environment, not the input, failed: an output folder that cannot be created or written, a
    full disk, a missing permission. The command ends with one line and exit status 3."""


class CompilerNotFoundError(RuntimeError):
    """No C compiler was found (set ``CC`` or install gcc/clang)."""


def did_you_mean(word: str, choices) -> str:
    """Return ``" (did you mean 'x'?)"`` for the closest of *choices*, or ``""``."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.5)
    return f" (did you mean {close[0]!r}?)" if close else ""
