"""The registry of the tasks a batch study runs on each sample: the built-in kinds and any registered.

A task kind (:class:`~spherectl.studies.taskkind.TaskKind`) is a function of a sample's robot and
the study's settings returning figures, with the declaration of both. Kinds live in :data:`TASKS`
under their name; :func:`register_task` adds one, which is how controller design and closed-loop
verification tasks plug in. A study may also name any importable function as ``kind =
"package.module:function"`` (settings then pass through unchecked, and the figures are whatever it
returns).

Built-in kinds: ``onset_speed``, ``scenario``, ``speed_hold`` (:mod:`spherectl.studies.robot_tasks`),
``lqr_design``, ``lqr_verification``, ``mpc_verification`` (:mod:`spherectl.studies.controller_tasks`).

Extension point: another controller plugs in as one more kind, a function of ``(params, settings,
nominal=...)`` declared as a :class:`~spherectl.studies.taskkind.TaskKind` with ``needs_nominal`` and
registered with :func:`register_task`; the verification scenarios take any
:class:`~spherectl.simulation.controller.Controller`.
"""

from __future__ import annotations

import importlib

from ..exceptions import ParameterError, StudyError, did_you_mean
from .controller_tasks import LQR_DESIGN_TASK, LQR_VERIFICATION_TASK, MPC_VERIFICATION_TASK
from .robot_tasks import ONSET_SPEED_TASK, SCENARIO_TASK, SPEED_HOLD_TASK
from .taskkind import TaskKind

__all__ = ["TASKS", "register_task", "task_kind"]

TASKS: dict[str, TaskKind] = {}
"""Task kinds by name: the built-in ones (module docstring) and any :func:`register_task` added."""


def register_task(kind: TaskKind, *, replace: bool = False) -> TaskKind:
    """Add *kind* to :data:`TASKS` (``replace=True`` to overwrite one of the same name)."""
    if not isinstance(kind, TaskKind):
        raise TypeError(f"register_task takes a TaskKind, got {type(kind).__name__}")
    if kind.name in TASKS and not replace:
        raise ParameterError(f"a task kind named {kind.name!r} is already registered; pass replace=True to "
                             "overwrite it")
    if kind.worst not in ("lowest", "highest"):
        raise ParameterError(f"task {kind.name!r}: worst = {kind.worst!r} must be 'lowest' or 'highest'")
    TASKS[kind.name] = kind
    return kind


def task_kind(name: str, *, where: str = "<study>") -> TaskKind:
    """The kind named *name*: a key of :data:`TASKS`, or ``"module:function"`` to import."""
    if name in TASKS:
        return TASKS[name]
    if ":" in name:
        module_name, _, attr = name.partition(":")
        try:
            obj = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError) as exc:
            raise StudyError(f"{where}: [task] kind = {name!r} cannot be imported: {exc}") from None
        if isinstance(obj, TaskKind):
            return obj
        if not callable(obj):
            raise StudyError(f"{where}: [task] kind = {name!r} is not callable")
        return TaskKind(name=name, function=obj, description=f"imported {name}")
    raise StudyError(f"{where}: [task] kind = {name!r} is not a task kind{did_you_mean(name, TASKS)}; kinds: "
                     f"{', '.join(TASKS)} (or \"package.module:function\")")


for _kind in (ONSET_SPEED_TASK, SCENARIO_TASK, SPEED_HOLD_TASK, LQR_DESIGN_TASK, LQR_VERIFICATION_TASK,
              MPC_VERIFICATION_TASK):
    register_task(_kind)
