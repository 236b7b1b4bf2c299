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
import importlib.metadata

from ..exceptions import ParameterError, StudyError, did_you_mean
from .controller_tasks import LQR_DESIGN_TASK, LQR_VERIFICATION_TASK, MPC_VERIFICATION_TASK
from .robot_tasks import ONSET_SPEED_TASK, SCENARIO_TASK, SPEED_HOLD_TASK
from .taskkind import TaskKind

__all__ = ["TASKS", "ALLOWED_PLUGINS", "ENTRY_POINT_GROUP", "register_task", "task_kind", "allow_plugin"]

ENTRY_POINT_GROUP = "spherectl.tasks"
"""The entry-point group through which an installed package offers task kinds."""

ALLOWED_PLUGINS: set[str] = set()
"""Modules a study may name in ``kind = "MODULE:function"`` (:func:`allow_plugin`, ``--allow-plugin``)."""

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


def allow_plugin(module: str) -> None:
    """Allow studies to name functions of the module *module* as ``kind = "module:function"``
    (what ``spherectl batch --allow-plugin MODULE`` does); the module is imported now, so a module
    that does not exist fails here with one line."""
    if not isinstance(module, str) or not module or not all(p.isidentifier() for p in module.split(".")):
        raise ParameterError(f"--allow-plugin {module!r} must be a dotted module name, e.g. mypackage.tasks")
    try:
        importlib.import_module(module)
    except ImportError as exc:
        raise ParameterError(f"--allow-plugin {module}: the module cannot be imported ({exc})") from None
    ALLOWED_PLUGINS.add(module)


def _entry_point(name: str):
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == name:
            return ep
    return None


def _as_kind(obj, name: str, where: str) -> TaskKind:
    if isinstance(obj, TaskKind):
        return obj
    if not callable(obj):
        raise StudyError(f"{where}: [task] kind = {name!r} is not a task kind or a function")
    return TaskKind(name=name, function=obj, description=f"plugin {name}")


def task_kind(name: str, *, where: str = "<study>") -> TaskKind:
    """The kind named *name*: a key of :data:`TASKS`, an entry point of the group
    :data:`ENTRY_POINT_GROUP`, or ``"module:function"`` of a module in :data:`ALLOWED_PLUGINS`."""
    if not isinstance(name, str):
        raise StudyError(f"{where}: [task] kind = {name!r} must be a string naming a task kind; kinds: "
                         f"{', '.join(TASKS)}")
    if name in TASKS:
        return TASKS[name]
    ep = _entry_point(name)
    if ep is not None:
        try:
            obj = ep.load()
        except Exception as exc:  # a broken installed plugin: one line, not a traceback
            raise StudyError(f"{where}: [task] kind = {name!r} (entry point {ep.value}) cannot be loaded: "
                             f"{type(exc).__name__}: {exc}") from None
        return _as_kind(obj, name, where)
    if ":" in name:
        module_name, _, attr = name.partition(":")
        if module_name not in ALLOWED_PLUGINS:
            raise StudyError(f"{where}: [task] kind = {name!r} names the module {module_name!r}, which is not an "
                             f"allowed plugin: a study file cannot import code; run with --allow-plugin "
                             f"{module_name} (or install it as a {ENTRY_POINT_GROUP!r} entry point)")
        try:
            obj = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError) as exc:
            raise StudyError(f"{where}: [task] kind = {name!r} cannot be imported: {exc}") from None
        return _as_kind(obj, name, where)
    raise StudyError(f"{where}: [task] kind = {name!r} is not a task kind{did_you_mean(name, TASKS)}; kinds: "
                     f"{', '.join(TASKS)} (or an entry point of {ENTRY_POINT_GROUP!r}, or MODULE:function "
                     "with --allow-plugin MODULE)")


for _kind in (ONSET_SPEED_TASK, SCENARIO_TASK, SPEED_HOLD_TASK, LQR_DESIGN_TASK, LQR_VERIFICATION_TASK,
              MPC_VERIFICATION_TASK):
    register_task(_kind)
