"""Software in the loop: an exported C controller behind spherectl's ``Controller`` interface, and recorded replays.

:class:`ExportedLqr` and :class:`ExportedMpc` load the shared library of an export
(:func:`~spherectl.export.build.build_library` with ``shared=True``) through :mod:`ctypes` and call
its ``step`` with the simulation-chart state mapped into the header's measurement struct (shell
quaternion, shell-frame angular velocity, joint angles and rates: what the robot's sensors give),
so that the nonlinear simulation and every verification scenario run with the C in the loop.

Two ways to compare a C controller with its Python original step by step:
:class:`RecordingController` records every call of a controller in the loop (time, state,
reference, torques, wall time, and where it was reset) and :func:`replay` feeds the same calls, in
the same order, to another controller -- which then evolves the same internal state (integrator,
held heading, last torques, warm start) and must return the same torques; :class:`ShadowedController`
runs a second controller beside the first in the loop and records how far apart they are.
"""

from __future__ import annotations

import ctypes
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..control import Reference
from ..control.mpc import PreviewReference
from ..exceptions import ParameterError
from ..model.sphere import SphereModel
from ..simulation.controller import Controller
from .ccode import c_array, c_identifier

__all__ = ["ExportedController", "ExportedLqr", "ExportedMpc", "ShadowedController", "StepInput", "RecordingController",
           "replay", "vectors_header", "load_exported"]

_MEASURED = ("quat_w", "quat_x", "quat_y", "quat_z", "omega_x", "omega_y", "omega_z", "drive_angle", "tilt",
             "drive_rate", "tilt_rate")


def _structs(real):
    class Measurement(ctypes.Structure):
        _fields_ = [("quat", real * 4), ("omega", real * 3), ("drive_angle", real), ("tilt", real),
                    ("drive_rate", real), ("tilt_rate", real)]

    class Ref(ctypes.Structure):
        _fields_ = [("speed", real), ("heading", real), ("yaw_rate", real), ("hold_heading", ctypes.c_int)]

    class Info(ctypes.Structure):
        _fields_ = [("qp_status", ctypes.c_int), ("iterations", ctypes.c_int), ("active", ctypes.c_int),
                    ("fallback", ctypes.c_int), ("max_state_slack", real), ("steps", ctypes.c_ulong),
                    ("fallbacks", ctypes.c_ulong)]

    return Measurement, Ref, Info


class ExportedController(Controller):
    """What both exported controllers share: the library, the state buffer, the measurement.

    Parameters
    ----------
    library : str or Path
        The shared library (``lib<prefix>.so``).
    prefix : str
        The export's prefix (its symbols' names).
    model : SphereModel
        The simulation-chart model whose states are measured.
    sample_time : float
        [s] the controller's period (the export's ``export.json``).
    precision : {"double", "single"}
        What the library was built with.
    """

    def __init__(self, library, prefix: str, model: SphereModel, sample_time: float, *, precision: str = "double"):
        if model.spec.chart != "simulation":
            raise ParameterError(f"an exported controller measures the simulation chart; got chart={model.spec.chart!r}")
        self.real = ctypes.c_double if precision == "double" else ctypes.c_float
        self.lib = ctypes.CDLL(str(Path(library).resolve()))
        self.prefix, self.sample_time, self.precision = prefix, float(sample_time), precision
        self.Measurement, self.Ref, self.Info = _structs(self.real)
        fn = self._fn
        fn("state_size").restype = ctypes.c_size_t
        self.state = ctypes.create_string_buffer(int(fn("state_size")()))
        fn("reset").argtypes = [ctypes.c_void_p]
        fn("init").argtypes = [ctypes.c_void_p]
        self._idx = [model.index(n) for n in _MEASURED]
        self.torque = (self.real * 2)()
        self.status: list[int] = []
        fn("init")(self.state)

    def _fn(self, name: str):
        return getattr(self.lib, f"{self.prefix}_{name}")

    def reset(self) -> None:
        """The library's ``reset`` (integrator, held heading, warm start); forget the statuses."""
        self._fn("reset")(self.state)
        self.status.clear()

    def measurement(self, x: np.ndarray):
        """The header's measurement struct of a simulation-chart state *x*."""
        v = np.asarray(x, dtype=float)[self._idx]
        m = self.Measurement()
        m.quat[:] = v[0:4].tolist()
        m.omega[:] = v[4:7].tolist()
        m.drive_angle, m.tilt, m.drive_rate, m.tilt_rate = (float(a) for a in v[7:11])
        return m

    def reference(self, ref: Reference):
        """The header's reference struct of a :class:`~spherectl.control.schedule.Reference`."""
        r = self.Ref()
        r.speed, r.yaw_rate = float(ref.speed), float(ref.yaw_rate)
        r.hold_heading = int(ref.heading is None)
        r.heading = 0.0 if ref.heading is None else float(ref.heading)
        return r


class ExportedLqr(ExportedController):
    """The exported gain-scheduled LQR (``<prefix>_step``); the reference as
    :class:`~spherectl.control.schedule.ScheduledLqr` takes it. A negative return code raises
    :class:`~spherectl.exceptions.ParameterError`, as the Python controller raises for the same input."""

    def __init__(self, library, prefix: str, model: SphereModel, sample_time: float, *, precision: str = "double"):
        super().__init__(library, prefix, model, sample_time, precision=precision)
        step = self._fn("step")
        step.argtypes = [ctypes.c_void_p, self.real, ctypes.POINTER(self.Measurement), ctypes.POINTER(self.Ref),
                         ctypes.POINTER(self.real)]
        step.restype = ctypes.c_int
        self._step = step
        law = self._fn("law")
        law.argtypes = [ctypes.POINTER(self.real), self.real, ctypes.POINTER(self.Ref), ctypes.POINTER(self.real)]
        law.restype = ctypes.c_int
        self._law = law

    def __call__(self, t: float, x: np.ndarray, reference) -> np.ndarray:
        """Torques ``(drive_torque, tilt_torque)`` [N m] from the C step."""
        ref = Reference.parse(reference)
        code = self._step(self.state, float(t), ctypes.byref(self.measurement(x)), ctypes.byref(self.reference(ref)),
                          self.torque)
        self.status.append(code)
        if code < 0:
            raise ParameterError(f"the exported LQR refused the step (code {code}): reference speed {ref.speed!r} m/s "
                                 "outside its grid, or a non-finite input")
        return np.array(self.torque[:], dtype=float)

    def law(self, design_state, speed: float, reference) -> np.ndarray:
        """The stateless law ``<prefix>_law`` (see the header) for design states *design_state*."""
        ref = Reference.parse(reference)
        x = (self.real * 10)(*map(float, design_state))
        code = self._law(x, float(speed), ctypes.byref(self.reference(ref)), self.torque)
        if code < 0:
            raise ParameterError(f"the exported LQR law refused the input (code {code})")
        return np.array(self.torque[:], dtype=float)


class ExportedMpc(ExportedController):
    """The exported linear MPC (``<prefix>_step``). A :class:`~spherectl.control.mpc.base.PreviewReference`
    is handed over as the preview array of stages ``1..N`` (``preview.at(t + k Ts)``), as the Python
    MPC reads it; :attr:`infos` keeps each step's QP outcome (``qp_status``, ``iterations``, ``fallback``).

    Parameters
    ----------
    horizon : int
        The export's horizon (``export.json``).
    """

    def __init__(self, library, prefix: str, model: SphereModel, sample_time: float, *, horizon: int,
                 precision: str = "double"):
        super().__init__(library, prefix, model, sample_time, precision=precision)
        self.horizon = int(horizon)
        step = self._fn("step")
        step.argtypes = [ctypes.c_void_p, self.real, ctypes.POINTER(self.Measurement), ctypes.POINTER(self.Ref),
                         ctypes.POINTER(self.Ref), ctypes.POINTER(self.real)]
        step.restype = ctypes.c_int
        self._step = step
        info = self._fn("last_info")
        info.argtypes = [ctypes.c_void_p]
        info.restype = ctypes.POINTER(self.Info)
        self._info = info
        self._preview = (self.Ref * self.horizon)()
        self.infos: list[dict] = []

    def reset(self) -> None:
        """The library's ``reset``; forget the statuses and QP outcomes."""
        super().reset()
        self.infos.clear()

    def preview_for(self, t: float, ref):
        """The C preview array of stages ``1..N`` of the reference *ref* at time *t* (``None`` when
        *ref* has no preview)."""
        if isinstance(ref, PreviewReference) and ref.preview is not None:
            for k in range(1, self.horizon + 1):
                self._preview[k - 1] = self.reference(ref.at(t + k * self.sample_time))
            return self._preview
        return None

    def __call__(self, t: float, x: np.ndarray, reference) -> np.ndarray:
        """Torques ``(drive_torque, tilt_torque)`` [N m] from the C step."""
        ref = Reference.parse(reference)
        preview = self.preview_for(t, ref)
        code = self._step(self.state, float(t), ctypes.byref(self.measurement(x)), ctypes.byref(self.reference(ref)),
                          preview, self.torque)
        self.status.append(code)
        if code < 0:
            raise ParameterError(f"the exported MPC refused the step (code {code}): reference speed {ref.speed!r} m/s "
                                 "outside its grid, or a non-finite input")
        info = self._info(self.state).contents
        self.infos.append({"qp_status": info.qp_status, "iterations": info.iterations, "active": info.active,
                           "fallback": bool(info.fallback), "max_state_slack": float(info.max_state_slack)})
        return np.array(self.torque[:], dtype=float)


class ShadowedController(Controller):
    """*primary* in the loop, *shadow* called with the same ``(t, x, reference)`` at every step.

    Attributes
    ----------
    differences : list of float
        Per step ``max |u_primary - u_shadow|`` [N m].
    shadow_torques, primary_torques : list of ndarray
    """

    def __init__(self, primary: Controller, shadow: Controller):
        if not math.isclose(primary.sample_time, shadow.sample_time, rel_tol=1e-12):
            raise ParameterError(f"sample times differ: {primary.sample_time!r} and {shadow.sample_time!r} s")
        self.primary, self.shadow = primary, shadow
        self.sample_time = primary.sample_time
        self.differences: list[float] = []
        self.primary_torques: list[np.ndarray] = []
        self.shadow_torques: list[np.ndarray] = []

    def reset(self) -> None:
        """Reset both controllers (the records are kept across runs; :meth:`clear` forgets them)."""
        self.primary.reset()
        self.shadow.reset()

    def clear(self) -> None:
        """Forget the recorded torques and differences."""
        self.differences.clear()
        self.primary_torques.clear()
        self.shadow_torques.clear()

    def __call__(self, t, x, reference):
        u = np.asarray(self.primary(t, x, reference), dtype=float)
        v = np.asarray(self.shadow(t, x, reference), dtype=float)
        self.primary_torques.append(u.copy())
        self.shadow_torques.append(v.copy())
        self.differences.append(float(np.max(np.abs(u - v))))
        return u


@dataclass(frozen=True)
class StepInput:
    """One recorded controller call.

    Attributes
    ----------
    t : float
        [s].
    x : ndarray
        The simulation-chart state.
    reference : object
        What the controller was given (a :class:`~spherectl.control.schedule.Reference`, with a preview
        or not).
    torque : ndarray
        [N m] what it returned.
    seconds : float
        Wall time of the call.
    reset : bool
        Whether the controller was reset before this call.
    """

    t: float
    x: np.ndarray
    reference: object
    torque: np.ndarray
    seconds: float
    reset: bool


class RecordingController(Controller):
    """*inner* in the loop, every call recorded as a :class:`StepInput` in :attr:`records` (kept across
    runs; :meth:`clear` forgets them)."""

    def __init__(self, inner: Controller):
        self.inner, self.sample_time = inner, inner.sample_time
        self.records: list[StepInput] = []
        self._reset = True

    def reset(self) -> None:
        """Reset *inner*; the next record is marked as following a reset."""
        self.inner.reset()
        self._reset = True

    def clear(self) -> None:
        """Forget the records."""
        self.records.clear()

    def __call__(self, t, x, reference):
        start = time.perf_counter()
        u = np.asarray(self.inner(t, x, reference), dtype=float)
        seconds = time.perf_counter() - start
        self.records.append(StepInput(float(t), np.array(x, dtype=float), reference, u.copy(), seconds, self._reset))
        self._reset = False
        return u


def replay(controller: Controller, records) -> np.ndarray:
    """The torques *controller* returns for the recorded calls *records* (reset where they were),
    as an array ``(steps, inputs)``."""
    out = []
    for r in records:
        if r.reset:
            controller.reset()
        out.append(np.asarray(controller(r.t, r.x, r.reference), dtype=float))
    return np.array(out)


def vectors_header(records, *, prefix: str, model: SphereModel, sample_time: float, horizon: int = 0,
                 steps: int | None = None) -> str:
    """A C header of recorded calls and the torques the Python controller gave, to check a port on
    the target: the firmware replays ``<prefix>_vector_*`` through ``<prefix>_step`` (resetting where
    ``reset`` says) and compares with ``<prefix>_vector_torque`` (docs/guide/firmware.md).

    Parameters
    ----------
    records : list of StepInput
        From a :class:`RecordingController` run (the first *steps* of them).
    prefix : str
        The export's prefix.
    model : SphereModel
        The simulation-chart model of the records' states.
    sample_time : float
        [s] the controller's (to evaluate a preview at the horizon's stages).
    horizon : int
        The MPC's horizon (0: an LQR, no preview arrays).
    """
    prefix = c_identifier(prefix)
    records = list(records)[:steps]
    idx = [model.index(n) for n in _MEASURED]
    meas, refs, hold, resets, previews, has_preview, torques = [], [], [], [], [], [], []
    for r in records:
        ref = Reference.parse(r.reference)
        meas.append(np.asarray(r.x, dtype=float)[idx])
        refs.append([ref.speed, 0.0 if ref.heading is None else ref.heading, ref.yaw_rate])
        hold.append(int(ref.heading is None))
        resets.append(int(r.reset))
        torques.append(np.asarray(r.torque, dtype=float))
        if horizon:
            stages = ([ref.at(r.t + k * sample_time) for k in range(1, horizon + 1)]
                      if isinstance(ref, PreviewReference) and ref.preview is not None else [])
            has_preview.append(int(bool(stages)))
            previews.append([[s.speed, 0.0 if s.heading is None else s.heading, s.yaw_rate, int(s.heading is None)]
                             for s in stages] or [[0.0, 0.0, 0.0, 1]] * horizon)
    n = len(records)
    ints = lambda name, vals: f"static const int {name}[{len(vals)}] = {{{', '.join(map(str, vals))}}};\n"  # noqa: E731
    parts = [f"/* {prefix}_vectors.h -- {n} recorded steps of the Python controller (spherectl.export.vectors_header):\n"
             f" * measurement (quat w x y z, omega x y z, drive angle, tilt, drive rate, tilt rate), reference (speed,\n"
             f" * heading, yaw rate; hold_heading), reset before the step, the torques [N m] Python returned. */\n",
             f"#define {prefix.upper()}_N_VECTORS {n}\n", ints(f"{prefix}_vector_reset", resets),
             ints(f"{prefix}_vector_hold", hold),
             "static " + c_array("double", f"{prefix}_vector_measurement", meas),
             "static " + c_array("double", f"{prefix}_vector_reference", refs),
             "static " + c_array("double", f"{prefix}_vector_torque", torques)]
    if horizon:
        parts += [ints(f"{prefix}_vector_has_preview", has_preview),
                  "static " + c_array("double", f"{prefix}_vector_preview", previews)]
    return "".join(parts)


def load_exported(folder: str | Path, model: SphereModel, *, library: str | Path | None = None,
                  precision: str = "double") -> ExportedController:
    """The controller of an export *folder* (its ``export.json``), loaded from *library* (default the
    folder's ``build-<precision>/lib<prefix>.so``, built by :func:`~spherectl.export.build.build_library`)."""
    folder = Path(folder)
    try:
        manifest = json.loads((folder / "export.json").read_text())
    except FileNotFoundError:
        raise ParameterError(f"{str(folder)!r} is not an export folder: no export.json (spherectl export c)") from None
    prefix = manifest["prefix"]
    library = Path(library) if library else folder / f"build-{precision}" / f"lib{prefix}.so"
    if not library.is_file():
        raise ParameterError(f"library {str(library)!r} does not exist: build it with make -C {folder} shared "
                             f"PRECISION={precision} BUILD=build-{precision}")
    if manifest["kind"] == "lqr":
        return ExportedLqr(library, prefix, model, manifest["sample_time"], precision=precision)
    return ExportedMpc(library, prefix, model, manifest["sample_time"], horizon=manifest["horizon"], precision=precision)
