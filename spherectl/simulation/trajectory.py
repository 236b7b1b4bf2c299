"""The result of a simulation: a trajectory with named, unit-documented signals.

A :class:`Trajectory` holds the sampled simulation-chart states and inputs, the model
specification, parameters and joint constants, how the run ended (``status``, ``reason``,
``events``) and free metadata. Every signal of :data:`SIGNALS` is derived from the states on
demand with the model's own CasADi Functions, so a trajectory loaded back from disk gives the
same signals. It saves to CSV (a JSON metadata comment line, then a header of ``name [unit]``
columns: the signals, then the raw ``state:`` and ``input:`` columns, 17 significant digits) and
to NPZ (arrays plus JSON metadata), both written atomically, and :func:`load_trajectory` reads
either back. Plots: time histories, the path seen from above, energy.
"""

from __future__ import annotations

import functools
import io
import json
import math
import platform
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from ..display import html_table, one_line
from .._version import __version__
from ..exceptions import SimulationError, did_you_mean
from ..figures import axes_for, figure_or_file
from ..fileio import JSON_CONVENTIONS, atomic_write_bytes, to_json, to_jsonable
from ..model.params import PARAM_NAMES, RobotParams
from ..model.sphere import ModelSpec, build_model

__all__ = ["Event", "Trajectory", "SIGNALS", "Signals", "COSTLY_SIGNALS", "load_trajectory", "STATUSES"]

STATUSES: tuple[str, ...] = ("completed", "event", "failed")

SIGNALS: dict[str, tuple[str, str]] = {
    "time": ("s", "time since the start of the run"),
    "x": ("m", "world X position of the shell centre"),
    "y": ("m", "world Y position of the shell centre"),
    "heading": ("rad", "heading psi of the axle frame about world Z (ZXY Euler angles of the shell), unwrapped"),
    "lean": ("rad", "lean phi of the axle: its elevation above horizontal, positive with the +y end up"),
    "shell_pitch": ("rad", "attitude angle of the shell about its axle (ZXY spin), wrapped to (-pi, pi]"),
    "spin": ("rad", "cumulative rotation of the shell about its axle (shell_pitch unwrapped)"),
    "pendulum_pitch": ("rad", "absolute pitch of the pendulum about the axle, spin + drive angle (0: hanging)"),
    "tilt": ("rad", "tilt joint angle beta"),
    "drive_angle": ("rad", "drive joint angle alpha (pendulum relative to the shell)"),
    "forward_speed": ("m/s", "centre velocity along the direction of travel (cos heading, sin heading)"),
    "yaw_rate": ("rad/s", "rate of the heading"),
    "turn_radius": ("m", "forward_speed / yaw_rate (NaN where |yaw_rate| < 1e-9 rad/s)"),
    "drive_torque": ("N m", "drive motor torque (NaN for a locked drive: its holding torque is a constraint force)"),
    "tilt_torque": ("N m", "tilt motor torque (NaN for a locked tilt)"),
    "energy": ("J", "total mechanical energy, potential from the ground"),
    "power_balance_residual": ("W", "d(energy)/dt minus (input power - dissipated power); zero for exact dynamics"),
    "constraint_residual": ("m/s", "speed of the shell's material point at the contact (zero when rolling)"),
    "quaternion_norm_drift": ("1", "|q| - 1 of the attitude quaternion"),
    "pendulum_swing": ("rad", "angle of the pendulum from hanging straight down, in [0, pi]"),
}
"""Name -> (unit, description) of every signal a trajectory provides."""


@dataclass(frozen=True)
class Event:
    """Something that happened during a run: its name, time [s] and a sentence."""

    name: str
    time: float
    description: str


@dataclass(eq=False)
class Trajectory:
    """A simulated run (see the module docstring).

    Attributes
    ----------
    spec : ModelSpec
        The simulation-chart model that produced it.
    params : RobotParams
    constants : ndarray
        Joint constants (``model.constant_names``).
    t : ndarray, shape (n,)
        Sample times [s].
    x : ndarray, shape (n, nx)
        Simulation-chart states.
    u : ndarray, shape (n, nu)
        Inputs applied from each sample time on.
    status : {"completed", "event", "failed"}
    reason : str
    events : list of Event
    metadata : dict
    reference : dict, optional
        What a closed-loop run was asked to do, at every sample: ``{"speed": [m/s], "heading": [rad]}``
        arrays (``nan`` where the heading was held), for plots; not saved to files. Given as the
        callable ``t -> reference`` the controller was handed, it is sampled at :attr:`t` here (so the
        trajectory stays picklable for the process pools).
    """

    spec: ModelSpec
    params: RobotParams
    constants: np.ndarray
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    status: str
    reason: str
    events: list = field(default_factory=list)
    metadata: dict = field(default_factory=dict)
    reference: object = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise SimulationError(f"status = {self.status!r} must be one of {STATUSES}")
        self.t = np.asarray(self.t, dtype=float)
        if callable(self.reference):
            refs = [self.reference(float(t)) for t in self.t]
            self.reference = {"speed": np.array([float(getattr(r, "speed", math.nan)) for r in refs]),
                              "heading": np.array([math.nan if getattr(r, "heading", None) is None
                                                   else float(r.heading) for r in refs])}
        self.x = np.asarray(self.x, dtype=float).reshape(len(self.t), -1)
        self.u = np.asarray(self.u, dtype=float).reshape(len(self.t), -1)
        self.constants = np.asarray(self.constants, dtype=float).ravel()

    # ------------------------------------------------------------------ signals
    def __repr__(self) -> str:
        return one_line("Trajectory", chart=self.spec.chart, status=self.status,
                        duration_s=float(self.t[-1] - self.t[0]) if len(self.t) else 0.0, samples=len(self.t),
                        events=len(self.events))

    def _repr_html_(self) -> str:
        return html_table("Trajectory", [("chart", self.spec.chart), ("status", f"{self.status} ({self.reason})"),
                                         ("duration [s]", float(self.t[-1] - self.t[0]) if len(self.t) else 0.0),
                                         ("samples", len(self.t)), ("events", len(self.events))])

    @property
    def model(self):
        """The (cached) model of :attr:`spec`."""
        return build_model(self.spec)

    @property
    def ok(self) -> bool:
        """True unless the run failed."""
        return self.status != "failed"

    @functools.cached_property
    def signals(self) -> Signals:
        """Every signal of :data:`SIGNALS`, as arrays over the samples (a read-only mapping,
        :class:`Signals`)."""
        return compute_signals(self.spec, self.params, self.constants, self.t, self.x, self.u)

    def signal(self, name: str) -> np.ndarray:
        """One signal by name (see :data:`SIGNALS`)."""
        if name not in SIGNALS:
            raise KeyError(f"{name!r} is not a signal{did_you_mean(name, SIGNALS)}; signals: {', '.join(SIGNALS)}")
        return self.signals[name]

    def state(self, name: str) -> np.ndarray:
        """One raw state variable by name (``model.state_names``)."""
        return self.x[:, self.model.index(name)]

    def events_named(self, name: str) -> list[Event]:
        """The events called *name* (e.g. ``"lean_limit"``), in time order."""
        return [e for e in self.events if e.name == name]

    # ------------------------------------------------------------------ files
    def full_metadata(self) -> dict:
        """Metadata as written to files: model, parameters, constants, outcome, versions."""
        model = self.model
        return {
            "format": "spherectl-trajectory-1",
            "conventions": JSON_CONVENTIONS,
            "spec": {"chart": self.spec.chart, "drive": self.spec.drive, "tilt": self.spec.tilt,
                     "errata": list(self.spec.errata), "cmg": self.spec.cmg, "incline": self.spec.incline},
            "parameters": self.params.to_dict(),
            "constants": dict(zip(model.constant_names, self.constants.tolist())),
            "state_names": model.state_names,
            "input_names": model.input_names,
            "status": self.status,
            "reason": self.reason,
            "events": [{"name": e.name, "time": e.time, "description": e.description} for e in self.events],
            "versions": {"spherectl": __version__, "casadi": ca.__version__, "numpy": np.__version__,
                         "python": platform.python_version()},
            "run": to_jsonable(self.metadata, default=repr),
        }

    def to_csv(self, path) -> Path:
        """Write the signals and raw states/inputs as CSV (atomic); return the path."""
        path = Path(path)
        model = self.model
        columns = [(f"{n} [{SIGNALS[n][0]}]", self.signals[n]) for n in SIGNALS]
        columns += [(f"state:{v.name} [{v.unit}]", self.x[:, i]) for i, v in enumerate(model.state)]
        columns += [(f"input:{v.name} [{v.unit}]", self.u[:, i]) for i, v in enumerate(model.inputs)]
        buf = io.StringIO()
        buf.write("# " + to_json(self.full_metadata()) + "\n")
        buf.write(",".join(name for name, _ in columns) + "\n")
        data = np.column_stack([c for _, c in columns]) if len(self.t) else np.zeros((0, len(columns)))
        np.savetxt(buf, data, delimiter=",", fmt="%.17g")
        return atomic_write_bytes(path, buf.getvalue().encode())

    def to_npz(self, path) -> Path:
        """Write the states, inputs, times, constants and JSON metadata as NPZ (atomic)."""
        path = Path(path)
        buf = io.BytesIO()
        np.savez(buf, t=self.t, x=self.x, u=self.u, constants=self.constants,
                 metadata=np.array(to_json(self.full_metadata())))
        return atomic_write_bytes(path, buf.getvalue())

    # ------------------------------------------------------------------ plots
    def plot_time_histories(self, path=None, *, ax=None):
        """Lean, heading, pendulum pitch and tilt, speed and yaw rate, torques: the Figure, or
        written to *path* (PNG, atomic) and the path returned; drawn on *ax* (six ``Axes``, 3 x 2
        in row order, or a ``Figure``) when given."""
        s, t = self.signals, self.t
        fig, axes = axes_for(ax, 3, 2, figsize=(10, 7.5), what="plot_time_histories", sharex=True)
        panels = [
            ("attitude [deg]", [("lean", "lean"), ("heading", "heading")]),
            ("pendulum [deg]", [("pendulum_pitch", "pendulum pitch"), ("tilt", "tilt")]),
            ("forward speed [m/s]", [("forward_speed", "forward speed")]),
            ("yaw rate [deg/s]", [("yaw_rate", "yaw rate")]),
            ("torque [N m]", [("drive_torque", "drive"), ("tilt_torque", "tilt")]),
            ("position [m]", [("x", "x"), ("y", "y")]),
        ]
        for ax, (label, lines) in zip(axes.flat, panels):
            for name, text in lines:
                scale = 180 / math.pi if SIGNALS[name][0].startswith("rad") else 1.0
                ax.plot(t, s[name] * scale, label=text)
            ax.set_ylabel(label)
            ax.grid(True)
            if len(lines) > 1:
                ax.legend(fontsize=8)
        for ax in axes[-1]:
            ax.set_xlabel("time [s]")
        fig.suptitle(f"{self.metadata.get('scenario', 'simulation')}: {self.status} ({self.reason})", fontsize=9)
        return figure_or_file(fig, path)

    def plot_path(self, path=None, *, ax=None):
        """The centre's path on the ground, seen from above: the Figure, or written to *path*;
        drawn on *ax* (``Axes`` or ``Figure``) when given."""
        fig, ax = axes_for(ax, figsize=(6, 6), what="plot_path")
        s = self.signals
        ax.plot(s["x"], s["y"], lw=1.2)
        ax.plot(s["x"][:1], s["y"][:1], "go", label="start")
        ax.plot(s["x"][-1:], s["y"][-1:], "rs", label="end")
        ax.set(xlabel="X [m]", ylabel="Y [m]", title="path of the shell centre (top view)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True)
        ax.legend()
        return figure_or_file(fig, path)

    def plot_energy(self, path=None, *, ax=None):
        """Energy and the power-balance residual: the Figure, or written to *path*; drawn on *ax*
        (two ``Axes`` or a ``Figure``) when given."""
        s = self.signals
        fig, (a1, a2) = axes_for(ax, 2, 1, figsize=(7, 5), what="Trajectory.plot_energy", sharex=True)
        a1.plot(self.t, s["energy"])
        a1.set(ylabel="energy [J]", title="total mechanical energy")
        a2.plot(self.t, s["power_balance_residual"])
        a2.set(xlabel="time [s]", ylabel="dE/dt - power balance [W]")
        for ax in (a1, a2):
            ax.grid(True)
        return figure_or_file(fig, path)


# ---------------------------------------------------------------------- signals
COSTLY_SIGNALS: tuple[str, ...] = ("energy", "power_balance_residual", "constraint_residual")
"""The signals :class:`Signals` computes on first access: the model's energy, its balance residual (the
full dynamics at every sample) and the contact speed -- four fifths of the cost of all signals of a
run, and read only by the energy and constraint checks (a verification scenario reads none)."""


class Signals(Mapping):
    """The :data:`SIGNALS` of a run, name -> array over the samples, in :data:`SIGNALS`' order: a
    read-only mapping whose :data:`COSTLY_SIGNALS` are computed together on the first access to one
    of them (the same numbers as computed at once)."""

    def __init__(self, data: dict[str, np.ndarray], costly=None):
        self._data, self._costly = data, costly

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._data and self._costly is not None and name in COSTLY_SIGNALS:
            self._data.update(self._costly())
            self._costly = None
        return self._data[name]

    def __iter__(self):
        return iter(SIGNALS)

    def __len__(self) -> int:
        return len(SIGNALS)

    def __repr__(self) -> str:
        pending = "" if self._costly is None else f", {len(COSTLY_SIGNALS)} on first access"
        return f"Signals({len(SIGNALS)} signals{pending})"


def compute_signals(spec: ModelSpec, params: RobotParams, constants, t, x, u) -> Signals:
    """The :data:`SIGNALS` of states *x* (n, nx) and inputs *u* (n, nu) at times *t*
    (:data:`COSTLY_SIGNALS` on first access)."""
    model = build_model(spec)
    n = len(t)
    out: dict[str, np.ndarray] = {"time": np.asarray(t, dtype=float)}
    if n == 0:
        return Signals({name: np.zeros(0) for name in SIGNALS})
    pv = np.tile(params.to_vector()[:, None], n)
    cv = np.tile(np.asarray(constants, dtype=float).reshape(-1, 1), n)
    xt = x.T
    geo = model.geometry.map(n)(x=xt, p=pv, c=cv)
    kin = model.kinematics.map(n)(x=xt, p=pv, c=cv)
    rot = np.asarray(geo["shell_rotation"]).T.reshape(n, 3, 3).transpose(0, 2, 1)
    rot_p = np.asarray(geo["pendulum_rotation"]).T.reshape(n, 3, 3).transpose(0, 2, 1)
    omega = np.asarray(kin["shell_omega"]).T
    vel = np.asarray(kin["centre_velocity"]).T
    heading = np.unwrap(np.arctan2(-rot[:, 0, 1], rot[:, 1, 1]))
    lean = np.arcsin(np.clip(rot[:, 2, 1], -1.0, 1.0))
    pitch = np.arctan2(-rot[:, 2, 0], rot[:, 2, 2])
    spin = np.unwrap(pitch)
    alpha = np.asarray(kin["drive_angle"]).ravel() * np.ones(n)
    beta = np.asarray(kin["tilt"]).ravel() * np.ones(n)
    normal = np.column_stack([np.sin(heading) * np.sin(lean), -np.cos(heading) * np.sin(lean), np.cos(lean)])
    yaw_rate = np.einsum("ij,ij->i", omega, normal) / np.cos(lean)
    forward = vel[:, 0] * np.cos(heading) + vel[:, 1] * np.sin(heading)
    with np.errstate(divide="ignore", invalid="ignore"):
        radius = np.where(np.abs(yaw_rate) < 1e-9, np.nan, forward / yaw_rate)
    q = x[:, model.index("quat_w"):model.index("quat_w") + 4]
    out.update(
        x=x[:, 0].copy(), y=x[:, 1].copy(), heading=heading, lean=lean, shell_pitch=pitch, spin=spin,
        pendulum_pitch=spin + alpha, tilt=beta, drive_angle=alpha, forward_speed=forward, yaw_rate=yaw_rate,
        turn_radius=radius,
        drive_torque=_joint_torque(model, "drive", u, constants, alpha, np.asarray(kin["drive_rate"]).ravel()),
        tilt_torque=_joint_torque(model, "tilt", u, constants, beta, np.asarray(kin["tilt_rate"]).ravel()),
        quaternion_norm_drift=np.linalg.norm(q, axis=1) - 1.0,
        pendulum_swing=np.arccos(np.clip(rot_p[:, 2, 2], -1.0, 1.0)),
    )
    return Signals({name: out[name] for name in SIGNALS if name not in COSTLY_SIGNALS},
                   functools.partial(_costly_signals, spec, params, constants, x, u))


def _costly_signals(spec: ModelSpec, params: RobotParams, constants, x, u) -> dict[str, np.ndarray]:
    """The :data:`COSTLY_SIGNALS` of states *x* (n, nx) and inputs *u* (n, nu)."""
    model = build_model(spec)
    n = len(x)
    pv = np.tile(params.to_vector()[:, None], n)
    cv = np.tile(np.asarray(constants, dtype=float).reshape(-1, 1), n)
    xt, ut = x.T, u.T
    contact = np.asarray(model.constraint.map(n)(x=xt, p=pv, c=cv)["contact_velocity"]).T
    return {"energy": np.asarray(model.energy.map(n)(x=xt, p=pv, c=cv)["energy"]).ravel(),
            "power_balance_residual": np.asarray(_energy_rate_residual(spec).map(n)(xt, ut, pv, cv)).ravel(),
            "constraint_residual": np.linalg.norm(contact, axis=1)}


def _joint_torque(model, joint: str, u, constants, angle, rate) -> np.ndarray:
    mode = getattr(model.spec, joint)
    n = len(angle)
    if mode == "torque":
        return u[:, model.input_names.index(f"{joint}_torque")].copy()
    if mode == "passive":
        return np.zeros(n)
    if mode == "locked":
        return np.full(n, np.nan)
    ref = u[:, model.input_names.index(f"{joint}_reference")]
    kp = constants[model.constant_names.index(f"{joint}_servo_kp")]
    kd = constants[model.constant_names.index(f"{joint}_servo_kd")]
    return -kp * (angle - ref) - kd * rate


@functools.lru_cache(maxsize=None)
def _energy_rate_residual(spec: ModelSpec) -> ca.Function:
    """``(x, u, p, c) -> dE/dt - power_balance`` with ``dE/dt = dE/dx . xdot`` exact (AD)."""
    model = build_model(spec)
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", len(model.inputs))
    p = ca.SX.sym("p", len(PARAM_NAMES))
    c = ca.SX.sym("c", len(model.constants))
    energy = model.energy(x, p, c)[0]
    xdot = model.dynamics(x, u, p, c)
    balance = model.power(x, u, p, c)[2]
    return ca.Function("energy_rate_residual", [x, u, p, c], [ca.jtimes(energy, x, xdot) - balance])


# ---------------------------------------------------------------------- loading
def load_trajectory(path) -> Trajectory:
    """Read a trajectory written by :meth:`Trajectory.to_csv` or :meth:`Trajectory.to_npz`."""
    path = Path(path)
    if not path.exists():
        raise SimulationError(f"trajectory file {str(path)!r} does not exist")
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["metadata"]))
            t, x, u, c = data["t"], data["x"], data["u"], data["constants"]
    elif path.suffix == ".csv":
        with open(path) as fh:
            first = fh.readline()
            header = fh.readline().strip().split(",")
        if not first.startswith("# "):
            raise SimulationError(f"{path}: not a spherectl trajectory CSV (no metadata line)")
        meta = json.loads(first[2:])
        data = np.loadtxt(path, delimiter=",", skiprows=2, ndmin=2)
        cols = {name.split(" [")[0]: i for i, name in enumerate(header)}
        t = data[:, cols["time"]]
        x = np.column_stack([data[:, cols[f"state:{n}"]] for n in meta["state_names"]])
        u = np.column_stack([data[:, cols[f"input:{n}"]] for n in meta["input_names"]]) if meta["input_names"] \
            else np.zeros((len(t), 0))
        c = np.array([meta["constants"][n] for n in meta["constants"]])
    else:
        raise SimulationError(f"{path}: unknown trajectory format {path.suffix!r}; use .csv or .npz")
    if meta.get("format") != "spherectl-trajectory-1":
        raise SimulationError(f"{path}: format {meta.get('format')!r} is not spherectl-trajectory-1")
    s = meta["spec"]
    spec = ModelSpec(chart=s["chart"], drive=s["drive"], tilt=s["tilt"], errata=tuple(s["errata"]),
                     cmg=s.get("cmg", "none"), incline=bool(s.get("incline", False)))
    params = RobotParams(**meta["parameters"])
    events = [Event(e["name"], e["time"], e["description"]) for e in meta["events"]]
    return Trajectory(spec, params, c, t, x, u, meta["status"], meta["reason"], events, meta.get("run", {}))
