"""What a task kind declares: the function a study runs on every sample, its settings and figures.

A task kind is a function ``function(params, settings) -> dict`` of figures (numbers, booleans,
strings or ``None``) with a declaration of its settings (names and defaults, a check that
normalises them and names a wrong one) and of its figures (name -> unit and meaning), the figure
that ranks the worst samples, and whether it needs the study's nominal robot too. The registry
of kinds is :mod:`spherectl.studies.tasks`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

from ..exceptions import StudyError, did_you_mean
from ..model.params import RobotParams

__all__ = ["REQUIRED", "TaskKind"]


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED = _Required()
"""Default of a setting that a study must give."""


@dataclass(frozen=True)
class TaskKind:
    """A kind of task a study can run on every sample.

    Attributes
    ----------
    name : str
        Registry name (``[task] kind``).
    function : callable
        ``function(params: RobotParams, settings: dict) -> dict`` of figures. It may raise: the
        sample is then recorded as failed with the error. It must be importable by name
        (a module-level function) for the process-pool and Dask backends.
    description : str
        One line.
    settings : dict or None
        ``name -> default`` (:data:`REQUIRED` for none); ``None`` accepts any settings unchecked.
    figures : dict or None
        ``name -> "unit: meaning"``; ``None`` when the figures depend on the settings in a way
        only a run reveals.
    check : callable or None
        ``check(settings, where, root) -> dict``: normalise the completed settings (types,
        ranges, paths relative to *root*), raising :class:`~spherectl.studies.study.StudyError` that
        names the key.
    rank_by : str or None
        The figure whose extreme marks the worst samples by default.
    worst : {"lowest", "highest"}
        Which end of ``rank_by`` is worst.
    needs_nominal : bool
        Call ``function(params, settings, nominal=base)`` with the study's base robot too (a
        controller designed for the nominal robot, verified on the sample).
    """

    name: str
    function: Callable[[RobotParams, dict], dict]
    description: str = ""
    settings: Mapping[str, Any] | None = None
    figures: Mapping[str, str] | None = None
    check: Callable[[dict, str, Path], dict] | None = None
    rank_by: str | None = None
    worst: str = "lowest"
    needs_nominal: bool = False

    def check_settings(self, table: Mapping[str, Any], *, where: str = "<study>", root: Path | None = None) -> dict:
        """The completed, checked settings from a study's ``[task]`` table (without ``kind``)."""
        if self.settings is None:
            return dict(table)
        for key in table:
            if key not in self.settings:
                raise StudyError(f"{where}: [task] {key!r} is not a setting of task {self.name!r}"
                                 f"{did_you_mean(str(key), self.settings)}; settings: {', '.join(self.settings)}")
        merged = {k: table.get(k, v) for k, v in self.settings.items()}
        missing = [k for k, v in merged.items() if v is REQUIRED]
        if missing:
            raise StudyError(f"{where}: [task] {self.name!r} needs {', '.join(missing)}")
        if self.check is not None:
            merged = self.check(merged, where, root or Path.cwd())
        return merged

    def figure_names(self, settings: Mapping[str, Any] | None = None) -> list[str] | None:
        """Names of the figures this task returns (``None``: known only from a run)."""
        return None if self.figures is None else list(self.figures)
