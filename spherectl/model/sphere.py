"""The symbolic model: chart + joint modes + formulation -> compiled CasADi Functions.

Build once with :func:`build_model` (cached); the robot parameters are a symbolic input ``p``,
so a parameter sweep never rebuilds anything. Every Function takes the same named inputs:

=====  ===================================================================================
``x``  state, as listed by :attr:`SphereModel.state` (coordinates, then speeds)
``u``  inputs by joint mode: ``drive_torque``/``tilt_torque`` [N m] for a ``torque`` joint,
       ``drive_reference``/``tilt_reference`` [rad] for a ``servo`` joint, nothing otherwise
``p``  robot parameters, :meth:`RobotParams.to_vector` (PARAM_NAMES order)
``c``  joint constants: ``<joint>_lock_angle`` [rad] for a ``locked`` joint,
       ``<joint>_servo_kp`` [N m/rad] and ``<joint>_servo_kd`` [N m s/rad] for a ``servo`` joint
=====  ===================================================================================

Functions: ``dynamics`` (``xdot``), ``energy`` (``energy``, ``kinetic``, ``potential``),
``power`` (``input_power``, ``dissipated_power``, ``power_balance`` = input minus dissipation,
which equals d(energy)/dt), ``constraint`` (``contact_velocity``: velocity of the shell's
material point at the contact, zero when rolling without slip; ``centre_height_rate``),
``geometry`` (``shell_rotation``, ``pendulum_rotation``, ``centre``, ``pendulum_com``,
``contact_point``) and ``kinematics`` (``shell_omega``, ``pendulum_omega``, ``centre_velocity``,
``drive_angle``, ``tilt``, ``drive_rate``, ``tilt_rate``).

**Named parameters.** ``p`` stays one vector (15 entries before the real-robot extension, now :data:`PARAM_NAMES`) (so every caller, buffer binding and compiled
library keeps working), but its elements are CasADi symbols named after :data:`PARAM_NAMES`, so a
Function shows them itself: ``model.dynamics.sx_in("p")`` prints ``[shell_mass, shell_radius,
..., spin_damping]``, also after ``Function.save``/``Function.load``. The Function ``parameters``
builds ``p`` by name (one named input per parameter, units :data:`PARAM_UNITS`):
``model.parameters(shell_mass=1.0, ...)["p"]``; :meth:`RobotParams.to_vector` and
:meth:`RobotParams.from_vector` convert in Python.

Joint modes (DESIGN.md section 4, for the drive and the tilt joint alike): ``torque`` (the
motor torque is an input), ``passive`` (no motor torque, damping only), ``servo`` (motor torque
``-kp (angle - reference) - kd rate``), ``locked`` (the angle held by an ideal servo: a holonomic
constraint that removes the joint from the state).

Options: ``cmg`` adds the dual counter-rotating CMG pair (:mod:`spherectl.model.flywheels`) with its
gimbal in a joint mode (states ``gimbal_angle``, ``gimbal_rate``, ``flywheel_1_spin``,
``flywheel_2_spin``; input ``gimbal_torque`` in torque mode; a ``cmg`` Function with the rotors'
``angular_momentum``, ``rotor_energy`` and ``spin_energy``); ``incline`` tilts gravity in the
ground frame by the constant ``incline`` (:func:`spherectl.model.physics.gravity_vector`).

Errata switches (thesis chart only, DESIGN.md section 2): ``"pendulum_inertia"`` weights the
shell-frame components of the pendulum's angular velocity with its principal inertias (appendix
B); ``"spin_damping"`` puts the spin-damping force ``-f4 omega_Z`` on the psi equation alone.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np

from ..exceptions import ModelSpecError, did_you_mean
from .charts import CHARTS, PhysicalState, Variable
from .flywheels import rotor_pair
from .mechanics import Body, kane_equations, lagrange_equations, ldl_solve
from .params import PARAM_NAMES, RobotParams
from .physics import SymbolicParams, derive_kinematics, gravity_vector

__all__ = ["ModelSpec", "SphereModel", "PhysicalReader", "build_model", "simulation_model", "JOINT_MODES", "ERRATA"]

JointMode = Literal["torque", "passive", "servo", "locked"]
JOINT_MODES: tuple[str, ...] = ("torque", "passive", "servo", "locked")
ERRATA: dict[str, str] = {
    "pendulum_inertia": "appendix B's pendulum rotational energy in shell-frame components",
    "spin_damping": "thesis 4.28: spin damping -f4*omega_Z on the psi equation only",
}


@dataclass(frozen=True)
class ModelSpec:
    """Which model to build.

    Parameters
    ----------
    chart : {"simulation", "analysis", "thesis", "stand"}
        The coordinates (see :mod:`spherectl.model.charts`).
    drive, tilt : {"torque", "passive", "servo", "locked"}
        Joint modes.
    errata : tuple of str
        Thesis errata to switch on (thesis chart only): ``"pendulum_inertia"``,
        ``"spin_damping"``. Empty (the default) is the physically correct model.
    cmg : {"none", "torque", "passive", "servo", "locked"}
        The dual counter-rotating CMG pair on the pendulum (:mod:`spherectl.model.flywheels`), with its
        gimbal in the given joint mode; ``"none"`` (the default) leaves it out. Simulation and
        analysis charts only. Adds the constants ``cmg_spin_inertia`` and
        ``cmg_transverse_inertia`` [kg m^2] (per rotor).
    incline : bool
        Ground inclined by the constant ``incline`` [rad] (X up the slope; see
        :func:`spherectl.model.physics.gravity_vector`). Off: flat ground.
    thesis_shell_com : bool
        Thesis chart only: take the shell's centre-of-mass offset (``shell_com_offset``) into
        account. Off by default, so that the thesis reproduction stays bit for bit what it was:
        the offset couples the centre's rates to the angular ones in the Lagrange multiplier system,
        whose symbolic solve then rounds differently (1e-15) even when the offset is zero. The
        simulation and analysis charts (Kane) always include it, exactly.
    """

    chart: str = "simulation"
    drive: str = "torque"
    tilt: str = "torque"
    errata: tuple[str, ...] = ()
    cmg: str = "none"
    incline: bool = False
    thesis_shell_com: bool = False

    def __post_init__(self) -> None:
        if self.chart not in CHARTS:
            raise ModelSpecError(
                f"chart = {self.chart!r} is not a chart{did_you_mean(self.chart, CHARTS)}; "
                f"charts: {', '.join(CHARTS)}"
            )
        for joint in ("drive", "tilt"):
            mode = getattr(self, joint)
            if mode not in JOINT_MODES:
                raise ModelSpecError(
                    f"{joint} = {mode!r} is not a joint mode{did_you_mean(mode, JOINT_MODES)}; "
                    f"modes: {', '.join(JOINT_MODES)}"
                )
        errata = tuple(sorted(set(self.errata)))
        object.__setattr__(self, "errata", errata)
        for name in errata:
            if name not in ERRATA:
                raise ModelSpecError(
                    f"errata entry {name!r} is unknown{did_you_mean(name, ERRATA)}; "
                    f"known errata: {', '.join(ERRATA)}"
                )
        if errata and self.chart != "thesis":
            raise ModelSpecError(
                f"errata {list(errata)} apply to the thesis formulation only; use chart='thesis'"
            )
        cmg_modes = ("none",) + JOINT_MODES
        if self.cmg not in cmg_modes:
            raise ModelSpecError(
                f"cmg = {self.cmg!r} is not a gimbal mode{did_you_mean(self.cmg, cmg_modes)}; "
                f"modes: {', '.join(cmg_modes)}"
            )
        if self.cmg != "none" and self.chart == "thesis":
            raise ModelSpecError("cmg: the CMG pair is modelled in the simulation and analysis charts "
                                 "(Kane's method), not in the thesis chart; use chart='simulation'")
        if self.thesis_shell_com and self.chart != "thesis":
            raise ModelSpecError("thesis_shell_com applies to the thesis chart only (the simulation and analysis "
                                 "charts always include the shell's centre-of-mass offset)")
        if not isinstance(self.incline, bool):
            raise ModelSpecError(f"incline = {self.incline!r} must be True or False (the angle is the "
                                 "model constant 'incline')")


@dataclass(eq=False)
class SphereModel:
    """A built model: its variables and its CasADi Functions (see the module docstring)."""

    spec: ModelSpec
    state: list[Variable]
    inputs: list[Variable]
    constants: list[Variable]
    dynamics: ca.Function
    energy: ca.Function
    power: ca.Function
    constraint: ca.Function
    geometry: ca.Function
    kinematics: ca.Function
    cmg: ca.Function | None = None  # rotor angular momentum and energies, for models with the CMG pair
    parameters: ca.Function | None = None  # named parameters (one input each, PARAM_NAMES) -> the vector p
    build_seconds: float = 0.0
    _from_physical: object = field(default=None, repr=False)
    _jacobian: object = field(default=None, repr=False)  # dynamics_jacobian, or the callable that builds it

    @property
    def dynamics_jacobian(self) -> ca.Function:
        """``A = dxdot/dx``, ``B = dxdot/du`` (:func:`_dynamics_functions`), built on first use: its
        common-subexpression pass is most of a model's build (3.0 of 3.9 s for the thesis chart),
        and many models -- the thesis checks', the scenarios' -- are only integrated."""
        if not isinstance(self._jacobian, ca.Function):
            self._jacobian = self._jacobian()
        return self._jacobian

    # -------------------------------------------------------------- names
    @property
    def state_names(self) -> list[str]:
        """Names of the state entries, in order."""
        return [v.name for v in self.state]

    @property
    def input_names(self) -> list[str]:
        """Names of the input entries, in order."""
        return [v.name for v in self.inputs]

    @property
    def constant_names(self) -> list[str]:
        """Names of the joint constants, in order."""
        return [v.name for v in self.constants]

    @property
    def nx(self) -> int:
        """Length of the state vector."""
        return len(self.state)

    def index(self, name: str) -> int:
        """Position of the state variable *name*."""
        names = self.state_names
        if name not in names:
            raise KeyError(f"{name!r} is not a state of this model{did_you_mean(name, names)}; states: {names}")
        return names.index(name)

    def describe(self) -> str:
        """A plain-text table of the state, input and constant vectors."""
        lines = [f"model: chart={self.spec.chart} drive={self.spec.drive} tilt={self.spec.tilt}"
                 + (f" errata={list(self.spec.errata)}" if self.spec.errata else "")]
        for title, variables in (("state x", self.state), ("input u", self.inputs), ("constant c", self.constants)):
            lines.append(f"{title}:")
            if not variables:
                lines.append("  (none)")
            for i, v in enumerate(variables):
                lines.append(f"  [{i:2d}] {v.name:<22s} [{v.unit}]  {v.description}")
        return "\n".join(lines)

    # -------------------------------------------------------------- numeric helpers
    def check_vectors(self, x, u, c) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Coerce and check the sizes of x, u and c, with a message that names them."""
        out = []
        for label, value, variables in (("x", x, self.state), ("u", u, self.inputs), ("c", c, self.constants)):
            arr = np.zeros(0) if value is None else np.atleast_1d(np.asarray(value, dtype=float)).ravel()
            if arr.size != len(variables):
                raise ValueError(
                    f"{label} has {arr.size} entries; this model ({self.spec.chart}, drive="
                    f"{self.spec.drive}, tilt={self.spec.tilt}) takes {len(variables)}: "
                    f"{[v.name for v in variables]}"
                )
            out.append(arr)
        return out[0], out[1], out[2]

    def xdot(self, x, params: RobotParams, u=None, c=None) -> np.ndarray:
        """Numeric state derivative."""
        x, u, c = self.check_vectors(x, u, c)
        return np.asarray(self.dynamics(x, u, params.to_vector(), c)).ravel()

    def from_physical(self, state: PhysicalState, params: RobotParams) -> np.ndarray:
        """The state vector of this chart for a chart-free :class:`PhysicalState`."""
        return self._from_physical(state, params)

    @functools.cached_property
    def physical_function(self) -> ca.Function:
        """``physical(x, p, c) -> (centre, shell_rotation, shell_omega, drive_angle, tilt, drive_rate,
        tilt_rate)``: the outputs of :attr:`geometry` and :attr:`kinematics` that :meth:`to_physical`
        reads, as one Function (:class:`PhysicalReader` evaluates it on buffers)."""
        sym = ca.SX if self.kinematics.is_a("SXFunction") and self.geometry.is_a("SXFunction") else ca.MX
        x, p, c = (sym.sym(n, self.kinematics.size1_in(i)) for i, n in enumerate(("x", "p", "c")))
        kin, geo = self.kinematics(x=x, p=p, c=c), self.geometry(x=x, p=p, c=c)
        names = ("centre", "shell_rotation", "shell_omega", "drive_angle", "tilt", "drive_rate", "tilt_rate")
        return ca.Function("physical", [x, p, c], [ca.densify(geo[n] if n in geo else kin[n]) for n in names], ["x", "p", "c"],
                           list(names))

    def physical_reader(self, params: RobotParams, c=None) -> PhysicalReader:
        """:meth:`to_physical` for one parameter set and joint constants, without CasADi's argument
        conversion per call (:class:`PhysicalReader`; the same numbers)."""
        return PhysicalReader(self, params, c)

    def to_physical(self, x, params: RobotParams, c=None) -> PhysicalState:
        """The chart-free state of a state vector of this model."""
        x, _, c = self.check_vectors(x, np.zeros(len(self.inputs)), c)
        out = self.kinematics(x=x, p=params.to_vector(), c=c)
        geo = self.geometry(x=x, p=params.to_vector(), c=c)
        names = self.state_names
        value = lambda name, default=0.0: float(x[names.index(name)]) if name in names else default  # noqa: E731
        return PhysicalState(
            centre=np.asarray(geo["centre"]).ravel()[:2],
            shell_rotation=np.asarray(geo["shell_rotation"]),
            shell_omega=np.asarray(out["shell_omega"]).ravel(),
            alpha=float(out["drive_angle"]),
            beta=float(out["tilt"]),
            alpha_dot=float(out["drive_rate"]),
            beta_dot=float(out["tilt_rate"]),
            gimbal_angle=value("gimbal_angle", float(c[self.constant_names.index("gimbal_lock_angle")])
                               if "gimbal_lock_angle" in self.constant_names else 0.0),
            gimbal_rate=value("gimbal_rate"),
            flywheel_spin=(value("flywheel_1_spin"), value("flywheel_2_spin")),
        )


@dataclass
class _Joint:
    """The input and constant variables of one joint in its mode, their symbols, and the motor
    torque they define."""

    joint: str
    mode: str
    inputs: list[Variable] = field(default_factory=list)
    constants: list[Variable] = field(default_factory=list)
    input_symbols: list = field(default_factory=list)
    constant_symbols: list = field(default_factory=list)

    @classmethod
    def create(cls, joint: str, mode: str, angle_name: str) -> "_Joint":
        j = cls(joint, mode)
        if mode == "torque":
            j._input(f"{joint}_torque", "N m", f"{joint} motor torque (on the pendulum; its reaction on the shell)")
        elif mode == "servo":
            j._input(f"{joint}_reference", "rad", f"servo reference for the {angle_name}")
            j._constant(f"{joint}_servo_kp", "N m/rad", f"{joint} servo stiffness")
            j._constant(f"{joint}_servo_kd", "N m s/rad", f"{joint} servo damping (besides the joint's own)")
        elif mode == "locked":
            j._constant(f"{joint}_lock_angle", "rad", f"{angle_name} held by the lock")
        return j

    def _input(self, name, unit, text):
        self.inputs.append(Variable(name, unit, text))
        self.input_symbols.append(ca.SX.sym(name))

    def _constant(self, name, unit, text):
        self.constants.append(Variable(name, unit, text))
        self.constant_symbols.append(ca.SX.sym(name))

    @property
    def free(self) -> bool:
        return self.mode != "locked"

    @property
    def lock_angle(self):
        return self.constant_symbols[0] if self.mode == "locked" else None

    def motor_torque(self, angle, rate):
        """Motor torque of the joint: the input, the servo law, or zero (passive, locked)."""
        if self.mode == "torque":
            return self.input_symbols[0]
        if self.mode == "servo":
            kp, kd = self.constant_symbols
            return -kp * (angle - self.input_symbols[0]) - kd * rate
        return ca.SX(0)


def _dynamics_functions(lhs, rhs, coordinate_rates, x, u, p, c, n_speeds, *, spd: bool):
    """The ``dynamics`` Function of the implicit form ``lhs(x) w = rhs(x, u)``, ``xdot =
    [coordinate_rates; w[:n_speeds]]``, and a callable that builds ``dynamics_jacobian`` (on first
    use: :attr:`SphereModel.dynamics_jacobian`).

    The small linear system is solved symbolically (an ``L D L^T`` factorisation when *spd*,
    i.e. Kane's mass matrix, else CasADi's symbolic QR) so that both Functions
    are pure SX, which evaluates fastest in CasADi's virtual machine and generates plain C;
    the Jacobians ``A = dxdot/dx`` and ``B = dxdot/du`` are exact (algorithmic
    differentiation). Common subexpressions are merged with ``casadi.cse``. (Measured on the
    analysis chart: an MX variant with a numeric QR at run time and implicit differentiation
    for the Jacobian was slower in both, 10 vs 8 us and 152 vs 91 us per call.)
    """
    solution = ldl_solve(lhs, rhs) if spd else ca.solve(lhs, rhs)
    xdot = ca.cse(ca.vertcat(coordinate_rates, solution[:n_speeds]))
    names = ["x", "u", "p", "c"]
    dynamics = ca.Function("dynamics", [x, u, p, c], [xdot], names, ["xdot"])

    def jacobian() -> ca.Function:  # built on first use (SphereModel.dynamics_jacobian)
        jac_x = ca.cse(ca.densify(ca.jacobian(xdot, x)))
        jac_u = ca.cse(ca.densify(ca.jacobian(xdot, u)))
        return ca.Function("dynamics_jacobian", [x, u, p, c], [jac_x, jac_u], names, ["A", "B"])

    return dynamics, jacobian


def simulation_model(drive: str = "torque", tilt: str = "torque") -> "SphereModel":
    """The standard model of the nonlinear simulation: the singularity-free simulation chart with
    the given joint modes (default: torque on drive and tilt, the plant every controller acts on).
    Built once per joint modes (:func:`build_model` caches)."""
    return build_model(ModelSpec(chart="simulation", drive=drive, tilt=tilt))


@functools.lru_cache(maxsize=None)
def build_model(spec: ModelSpec = ModelSpec()) -> SphereModel:
    """Derive and compile the model for *spec* (cached: building twice returns the same object).

    Examples
    --------
    >>> import spherectl as sc
    >>> model = sc.build_model(sc.ModelSpec(chart="analysis", tilt="locked"))
    >>> model.state_names[:5]
    ['x', 'y', 'heading', 'lean', 'spin']
    """
    if not isinstance(spec, ModelSpec):
        raise TypeError(f"spec must be a ModelSpec, got {type(spec).__name__}")
    start = time.perf_counter()
    chart = CHARTS[spec.chart]
    P = SymbolicParams.create()
    drive = _Joint.create("drive", spec.drive, "drive angle alpha")
    tilt = _Joint.create("tilt", spec.tilt, "tilt angle beta")
    gimbal = _Joint.create("gimbal", spec.cmg, "gimbal angle delta") if spec.cmg != "none" else None
    drive_free, tilt_free = drive.free, tilt.free
    sym = chart.symbols(P, drive_free, tilt_free, drive.lock_angle, tilt.lock_angle)
    coordinates, speeds = list(sym.coordinates), list(sym.speeds)
    q, u_speeds, qdot = sym.q, sym.u, sym.qdot
    extra_constants, extra_constant_symbols = [], []

    def constant(name, unit, text):
        extra_constants.append(Variable(name, unit, text))
        extra_constant_symbols.append(ca.SX.sym(name))
        return extra_constant_symbols[-1]

    if gimbal is not None:
        if gimbal.free:
            delta, delta_dot = ca.SX.sym("gimbal_angle"), ca.SX.sym("gimbal_rate")
            q, qdot, u_speeds = ca.vertcat(q, delta), ca.vertcat(qdot, delta_dot), ca.vertcat(u_speeds, delta_dot)
            coordinates.append(Variable("gimbal_angle", "rad", "CMG gimbal angle delta (rotor 1 at +delta, rotor 2 at -delta about the pendulum z axis)"))
            speeds.append(Variable("gimbal_rate", "rad/s", "CMG gimbal rate delta-dot"))
        else:
            delta, delta_dot = gimbal.lock_angle, ca.SX(0)
        spins = ca.SX.sym("flywheel_spin", 2)
        u_speeds = ca.vertcat(u_speeds, spins)
        speeds += [Variable(f"flywheel_{i}_spin", "rad/s", f"absolute spin rate of CMG rotor {i} about its axis")
                   for i in (1, 2)]
        spin_inertia = constant("cmg_spin_inertia", "kg m^2", "CMG rotor inertia about its spin axis (each rotor)")
        transverse_inertia = constant("cmg_transverse_inertia", "kg m^2",
                                      "CMG rotor (and gimbal) inertia about a transverse axis (each rotor)")
    incline = constant("incline", "rad", "inclination of the ground plane; X points up the slope") if spec.incline else None

    kin = derive_kinematics(P, q, qdot, sym.shell_rotation, sym.centre, sym.alpha, sym.beta,
                            gravity=gravity_vector(P, incline),
                            shell_com=chart.method == "kane" or spec.thesis_shell_com)
    rotors = None
    if gimbal is not None:
        rotors = rotor_pair(q, qdot, kin.pendulum_rotation, delta, (spins[0], spins[1]), spin_inertia,
                            transverse_inertia)

    u_syms = drive.input_symbols + tilt.input_symbols + (gimbal.input_symbols if gimbal else [])
    c_syms = (drive.constant_symbols + tilt.constant_symbols + (gimbal.constant_symbols if gimbal else [])
              + extra_constant_symbols)
    u = ca.vertcat(*u_syms) if u_syms else ca.SX(0, 1)
    c = ca.vertcat(*c_syms) if c_syms else ca.SX(0, 1)
    drive_motor = drive.motor_torque(kin.alpha, kin.alpha_dot)
    tilt_motor = tilt.motor_torque(kin.beta, kin.beta_dot)
    # the gimbal motor's generalized force and power (virtual power gimbal_torque * delta_dot)
    gimbal_forces = ca.SX.zeros(u_speeds.numel(), 1)
    gimbal_power = ca.SX(0)
    if gimbal is not None and gimbal.free:
        gimbal_motor = gimbal.motor_torque(delta, delta_dot)
        gimbal_forces = ca.jacobian(delta_dot, u_speeds).T * gimbal_motor
        gimbal_power = gimbal_motor * delta_dot

    thesis_pendulum = "pendulum_inertia" in spec.errata
    kinetic = kin.kinetic_energy(P, thesis_pendulum_inertia=thesis_pendulum)
    if rotors is not None:
        kinetic += rotors.kinetic_energy()
    potential = kin.potential_energy(P)
    if tilt_free:
        potential += kin.stop_potential(P)  # the tilt end stops' springs (zero stiffness: exactly 0)

    spin_term = None
    if chart.method == "kane":
        bodies = [
            Body(P.ms, kin.shell_com_velocity, kin.shell_omega, kin.shell_rotation, P.shell_inertia),
            Body(P.mp, kin.pendulum_velocity, kin.pendulum_omega, kin.pendulum_rotation, P.pendulum_inertia),
        ] + (rotors.bodies() if rotors is not None else []) + [
            Body(P.mh, kin.hub_velocity, kin.hub_omega, kin.hub_rotation, P.hub_inertia),  # zero when hub-less
        ]
        q_gen = kin.generalized_forces(P, u_speeds, drive_motor, tilt_motor, gravity=True,
                                       drive_free=drive_free, tilt_free=tilt_free) + gimbal_forces
        lhs, rhs = kane_equations(q, u_speeds, qdot, bodies, q_gen)
        coordinate_rates = qdot
    else:
        if "spin_damping" in spec.errata:
            spin_term = ca.SX.zeros(sym.u.numel(), 1)
            spin_term[0] = -P.f4 * kin.shell_omega[2]  # psi is the first coordinate
        q_gen = kin.generalized_forces(P, sym.u, drive_motor, tilt_motor, gravity=False,
                                       drive_free=drive_free, tilt_free=tilt_free,
                                       thesis_spin_damping=spin_term)
        v_rolling = P.r * ca.cross(kin.shell_omega, ca.vertcat(0, 0, 1))
        rolling = kin.centre_velocity[:2] - v_rolling[:2]
        lhs, rhs = lagrange_equations(sym.q, sym.u, kinetic - potential, q_gen, rolling)
        coordinate_rates = sym.u
    x = ca.vertcat(q, u_speeds)
    dynamics, jacobian = _dynamics_functions(lhs, rhs, coordinate_rates, x, u, P.p, c, u_speeds.numel(),
                                             spd=chart.method == "kane")

    state = coordinates + speeds
    names_in = ["x", "u", "p", "c"]
    energy_total = kinetic + potential
    p_in = kin.input_power(drive_motor, tilt_motor, drive_free=drive_free, tilt_free=tilt_free) + gimbal_power
    # The power of all non-conservative generalized forces (gravity excluded) along the motion.
    q_nc = kin.generalized_forces(P, u_speeds, drive_motor, tilt_motor, gravity=False,
                                  drive_free=drive_free, tilt_free=tilt_free,
                                  thesis_spin_damping=spin_term) + gimbal_forces
    p_nc = ca.dot(q_nc, u_speeds)
    energy = ca.Function("energy", [x, P.p, c], [energy_total, kinetic, potential],
                         ["x", "p", "c"], ["energy", "kinetic", "potential"])
    power = ca.Function("power", [x, u, P.p, c], [p_in, p_in - p_nc, p_nc], names_in,
                        ["input_power", "dissipated_power", "power_balance"])
    constraint = ca.Function("constraint", [x, P.p, c],
                             [kin.contact_velocity(P.r), kin.centre_velocity[2]],
                             ["x", "p", "c"], ["contact_velocity", "centre_height_rate"])
    geometry = ca.Function("geometry", [x, P.p, c],
                           [kin.shell_rotation, kin.pendulum_rotation, kin.centre, kin.pendulum_com,
                            kin.contact_point],
                           ["x", "p", "c"],
                           ["shell_rotation", "pendulum_rotation", "centre", "pendulum_com", "contact_point"])
    kinematics = ca.Function("kinematics", [x, P.p, c],
                             [kin.shell_omega, kin.pendulum_omega, kin.centre_velocity, kin.alpha,
                              kin.beta, kin.alpha_dot, kin.beta_dot],
                             ["x", "p", "c"],
                             ["shell_omega", "pendulum_omega", "centre_velocity", "drive_angle", "tilt",
                              "drive_rate", "tilt_rate"])

    n_chart_q = len(sym.coordinates)

    def from_physical(s: PhysicalState, params: RobotParams) -> np.ndarray:
        args = (s, drive_free, tilt_free) + ((params.shell_radius,) if chart.needs_radius else ())
        x_chart = chart.from_physical(*args)
        if gimbal is None:
            return x_chart
        q_part, u_part = list(x_chart[:n_chart_q]), list(x_chart[n_chart_q:])
        if gimbal.free:
            q_part.append(s.gimbal_angle)
            u_part.append(s.gimbal_rate)
        return np.array(q_part + u_part + list(s.flywheel_spin), dtype=float)

    cmg_function = None
    if rotors is not None:
        cmg_function = ca.Function("cmg", [x, P.p, c],
                                   [rotors.angular_momentum(), rotors.kinetic_energy(), rotors.spin_energy()],
                                   ["x", "p", "c"], ["angular_momentum", "rotor_energy", "spin_energy"])

    return SphereModel(
        spec=spec,
        state=state,
        inputs=drive.inputs + tilt.inputs + (gimbal.inputs if gimbal else []),
        constants=drive.constants + tilt.constants + (gimbal.constants if gimbal else []) + extra_constants,
        dynamics=dynamics,
        energy=energy,
        power=power,
        constraint=constraint,
        geometry=geometry,
        kinematics=kinematics,
        cmg=cmg_function,
        parameters=ca.Function("parameters", [P.p[i] for i in range(len(PARAM_NAMES))], [P.p], list(PARAM_NAMES),
                               ["p"]),
        build_seconds=time.perf_counter() - start,
        _from_physical=from_physical,
        _jacobian=jacobian,
    )


class PhysicalReader:
    """``model.to_physical(x, params, c)`` for fixed *params* and *c*: :attr:`SphereModel.physical_function`
    evaluated through CasADi's buffer interface, the arrays bound once (a plain call of the two
    Functions converts every argument and result: about 0.25 ms against some microseconds here)."""

    def __init__(self, model: SphereModel, params: RobotParams, c=None):
        _, _, c = model.check_vectors(np.zeros(model.nx), np.zeros(len(model.inputs)), c)
        self.model, self._p, self._c = model, params.to_vector(), c.copy()
        names = model.state_names
        self._gimbal = (names.index("gimbal_angle") if "gimbal_angle" in names else None,
                        names.index("gimbal_rate") if "gimbal_rate" in names else None,
                        float(c[model.constant_names.index("gimbal_lock_angle")])
                        if "gimbal_lock_angle" in model.constant_names else 0.0)
        self._spins = tuple(names.index(n) if n in names else None for n in ("flywheel_1_spin", "flywheel_2_spin"))
        self._bind()

    def _bind(self) -> None:
        fn = self.model.physical_function
        self._x = np.zeros(self.model.nx)
        self._out = [np.zeros(fn.size_out(i), order="F") for i in range(fn.n_out())]
        self._buf, self._eval = fn.buffer()
        for i, arr in enumerate((self._x, self._p, self._c)):
            self._buf.set_arg(i, memoryview(arr))
        for i, arr in enumerate(self._out):
            self._buf.set_res(i, memoryview(arr.reshape(-1, order="F")))

    def load(self, x) -> np.ndarray:
        """Write the state vector *x* into the bound input (checked as :meth:`SphereModel.check_vectors` does);
        returns that input (write it in place and call :meth:`evaluate_loaded`)."""
        x = np.asarray(x, dtype=float).ravel()
        if x.size != self._x.size:
            self.model.check_vectors(x, np.zeros(len(self.model.inputs)), self._c)  # raises, naming x
        self._x[:] = x
        return self._x

    def evaluate_loaded(self) -> list[np.ndarray]:
        """:attr:`SphereModel.physical_function`'s outputs of the loaded state, the bound column-major arrays
        (overwritten by the next evaluation)."""
        self._eval()
        return self._out

    def __call__(self, x) -> PhysicalState:
        """The chart-free state of the state vector *x* (checked as :meth:`SphereModel.check_vectors` does)."""
        self.load(x)
        self._eval()
        centre, rotation, omega, alpha, beta, alpha_dot, beta_dot = self._out
        ig, igr, lock = self._gimbal
        return PhysicalState(centre=centre.ravel()[:2].copy(), shell_rotation=rotation.copy(),
                             shell_omega=omega.ravel().copy(), alpha=float(alpha[0, 0]), beta=float(beta[0, 0]),
                             alpha_dot=float(alpha_dot[0, 0]), beta_dot=float(beta_dot[0, 0]),
                             gimbal_angle=float(x[ig]) if ig is not None else lock,
                             gimbal_rate=float(x[igr]) if igr is not None else 0.0,
                             flywheel_spin=tuple(float(x[i]) if i is not None else 0.0 for i in self._spins))
