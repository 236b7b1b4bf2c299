"""The identification problem on the CasADi model: data, shooting functions, residuals (issue 15 item 4).

A segment's measured signals are resampled on a uniform grid of step ``dt``. The model is
integrated by a fixed-step RK4 (``substeps`` steps per sample) written with CasADi calls of the
model's ``dynamics``, so every derivative below is exact (algorithmic differentiation), never a
finite difference. Two formulations of the same least-squares problem are built from one
*interval function* ``(x_node, p) -> (x_next_node, outputs at the interval's samples)``:

* **multiple shooting** (the solver's): the states at every ``shooting_interval`` are unknowns too,
  tied by continuity constraints; a free swing that the model misses in phase early cannot drag
  the whole fit into a local minimum, and the problem is sparse;
* **single shooting** (for the covariance and for validation): the residual as a function of the
  parameters, sensor offsets and each segment's initial state alone.

Residuals are ``(measured - model output - offset) / sigma`` per signal, plus ``(theta -
prior mean) / prior sigma`` for parameters with a prior.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..exceptions import ParameterError
from ..model.params import PARAM_NAMES, RobotParams
from ..model.sphere import SphereModel
from .logs import resample

__all__ = ["SegmentData", "FreeParameter", "Problem", "interval_function"]


@dataclass(frozen=True)
class FreeParameter:
    """A free entry of the parameter vector (a :data:`PARAM_NAMES` name) with bounds and an optional
    Gaussian prior ``(mean, sigma)``."""

    name: str
    initial: float
    lower: float = -np.inf
    upper: float = np.inf
    prior: tuple[float, float] | None = None


@dataclass
class SegmentData:
    """One segment on its uniform grid: ``y`` is ``(n_signals, n)`` in the order of ``signals``."""

    label: str
    t: np.ndarray
    y: np.ndarray
    signals: tuple[str, ...]
    x0_guess: np.ndarray = field(default=None)

    @classmethod
    def from_log(cls, label, t, values: dict, signals, dt, ns, model: SphereModel, base: np.ndarray):
        """Resample *values* (signal -> samples) on ``dt`` and trim to whole shooting intervals of *ns*
        samples; the initial-state guess takes each state from its measured signal (a rate from the
        measured angle's slope when the rate is not logged) and the rest from *base*."""
        grid, res = resample(t, values, dt)
        n = ((len(grid) - 1) // ns) * ns + 1
        if n < ns + 1:
            raise ParameterError(f"segment {label}: {grid[-1] - grid[0]:.3g} s is shorter than one shooting interval "
                                 f"({ns * dt:g} s)")
        grid = grid[:n]
        y = np.array([res[s][:n] for s in signals])
        x0 = np.array(base, dtype=float)
        names = model.state_names
        for s in signals:
            if s in names:
                x0[names.index(s)] = res[s][0]
        for name in names:
            if name.endswith("_rate") and name[:-5] in res and name not in res:
                x0[names.index(name)] = float(np.gradient(res[name[:-5]][:5], dt)[0])
        return cls(label, grid - grid[0], y, tuple(signals), x0)


def interval_function(model: SphereModel, dt: float, ns: int, substeps: int, c, out_idx) -> ca.Function:
    """``(x, p) -> (x after ns samples, outputs at the ns samples starting with x itself)``: RK4."""
    nx = model.nx
    x0 = ca.MX.sym("x", nx)
    p = ca.MX.sym("p", len(PARAM_NAMES))
    u = ca.DM.zeros(len(model.inputs), 1)
    cc = ca.DM(np.asarray(c, dtype=float).reshape(-1, 1)) if len(c) else ca.DM.zeros(0, 1)
    h = dt / substeps
    step_x = ca.MX.sym("xs", nx)
    f = lambda z: model.dynamics(z, u, p, cc)  # noqa: E731
    k1 = f(step_x)
    k2 = f(step_x + h / 2 * k1)
    k3 = f(step_x + h / 2 * k2)
    k4 = f(step_x + h * k3)
    rk4 = ca.Function("rk4", [step_x, p], [step_x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    x = x0
    ys = []
    for _ in range(ns):
        ys.append(x[out_idx])
        for _ in range(substeps):
            x = rk4(x, p)
    fn = ca.Function("interval", [x0, p], [x, ca.horzcat(*ys)], ["x", "p"], ["x_next", "y"])
    # a small model is expanded to SX (the RK4 chain inlined: a call costs about a twentieth of the MX
    # chain's in CasADi's virtual machine); a large one (the ground's analysis chart) stays a chain of
    # calls of the SX dynamics, whose expansion would take minutes
    size = model.dynamics.n_instructions() * 4 * substeps * ns
    return fn.expand() if size < EXPAND_LIMIT else fn


EXPAND_LIMIT = 200_000
"""Largest interval (dynamics instructions x RK4 stages) that :func:`interval_function` expands to SX."""


@dataclass
class Problem:
    """Everything a solve needs; built by :func:`spherectl.identification.study.build_problem`."""

    model: SphereModel
    base: RobotParams
    free: list[FreeParameter]
    offsets: list[str]  # signals with an estimated constant sensor offset
    segments: list[SegmentData]
    sigma: dict[str, float]
    dt: float
    ns: int
    substeps: int
    constants: np.ndarray
    fixed_initial: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        names = self.model.state_names
        self.signals = self.segments[0].signals
        for s in self.signals:
            if s not in names:
                raise ParameterError(f"signal {s!r} is not a state of the {self.model.spec.chart} model; states: "
                                     f"{', '.join(names)}")
        self.out_idx = [names.index(s) for s in self.signals]
        self.interval = interval_function(self.model, self.dt, self.ns, self.substeps, self.constants, self.out_idx)
        self.free_idx = [PARAM_NAMES.index(f.name) for f in self.free]
        self.estimated_states = [i for i, n in enumerate(names) if n not in self.fixed_initial]
        self.weights = np.array([1.0 / self.sigma.get(s, 1.0) for s in self.signals])

    # ------------------------------------------------------------------ parameter vector
    def p_of(self, theta):
        """The full parameter vector (CasADi or numpy) with *theta* in the free entries."""
        base = self.base.to_vector()
        if isinstance(theta, (ca.MX, ca.SX)):
            select = np.zeros((len(PARAM_NAMES), len(self.free)))
            keep = np.ones(len(PARAM_NAMES))
            for j, i in enumerate(self.free_idx):
                select[i, j], keep[i] = 1.0, 0.0
            return ca.DM(base * keep) + ca.DM(select) @ theta
        p = base.copy()
        p[self.free_idx] = np.asarray(theta, dtype=float).ravel()
        return p

    def n_intervals(self, seg: SegmentData) -> int:
        """Shooting intervals of *seg*."""
        return (seg.y.shape[1] - 1) // self.ns

    # ------------------------------------------------------------------ residuals
    def _segment_residual(self, seg, nodes, p, offsets):
        n = self.n_intervals(seg)
        mapped = self.interval.map(n)
        x_next, y = mapped(nodes[:, :n], ca.repmat(p, 1, n))
        y = ca.horzcat(y, nodes[self.out_idx, n])
        meas = ca.DM(seg.y)
        r = (meas - y - ca.repmat(offsets, 1, y.shape[1])) * ca.repmat(ca.DM(self.weights), 1, y.shape[1])
        return ca.vec(r.T), x_next - nodes[:, 1:]

    def _offset_vector(self, off_sym):
        parts = []
        k = 0
        for s in self.signals:
            if s in self.offsets:
                parts.append(off_sym[k])
                k += 1
            else:
                parts.append(ca.MX(0))
        return ca.vertcat(*parts)

    def prior_residual(self, theta):
        """``(theta_j - mean_j) / sigma_j`` for each free parameter with a prior."""
        out = [(theta[j] - f.prior[0]) / f.prior[1] for j, f in enumerate(self.free) if f.prior is not None]
        return ca.vertcat(*out) if out else ca.MX(0, 1)

    def single_shooting(self) -> ca.Function:
        """``z = [theta, offsets, x0 of each segment (estimated states)] -> residual`` (and its
        exact Jacobian ``J``); built once per problem."""
        if getattr(self, "_single", None) is None:
            self._single = self._build_single_shooting()
        return self._single

    def _build_single_shooting(self) -> ca.Function:
        theta = ca.MX.sym("theta", len(self.free))
        off = ca.MX.sym("off", len(self.offsets))
        offsets = self._offset_vector(off)
        # the interval on the free parameters alone: the fixed ones enter as constants, so the Jacobian
        # carries no derivative path through them (a quarter of the operations on the stand problem)
        xs, th = ca.MX.sym("xs", self.model.nx), ca.MX.sym("th", len(self.free))
        reduced = ca.Function("interval_free", [xs, th], list(self.interval(xs, self.p_of(th))))
        if self.interval.is_a("SXFunction"):
            reduced = reduced.expand()
        parts, rs = [theta, off], []
        for seg in self.segments:
            x0_free = ca.MX.sym(f"x0_{seg.label}", len(self.estimated_states))
            parts.append(x0_free)
            x = ca.MX(ca.DM(seg.x0_guess))
            for j, i in enumerate(self.estimated_states):
                x[i] = x0_free[j]
            ys = []
            for _ in range(self.n_intervals(seg)):
                x, y = reduced(x, theta)
                ys.append(y)
            y = ca.horzcat(*ys, x[self.out_idx])
            n = y.shape[1]
            r = (ca.DM(seg.y) - y - ca.repmat(offsets, 1, n)) * ca.repmat(ca.DM(self.weights), 1, n)
            rs.append(ca.vec(r.T))
        z = ca.vertcat(*parts)
        r = ca.vertcat(*rs, self.prior_residual(theta))
        return ca.Function("residual", [z], [r, ca.jacobian(r, z)], ["z"], ["r", "J"])

    def simulate(self, theta, offsets, x0s) -> list[np.ndarray]:
        """Model outputs ``(n_signals, n)`` of each segment from its initial state."""
        p = self.p_of(theta)
        off = np.zeros(len(self.signals))
        for k, s in enumerate(self.offsets):
            off[self.signals.index(s)] = offsets[k]
        out = []
        for seg, x0 in zip(self.segments, x0s):
            x, ys = ca.DM(x0), []
            for _ in range(self.n_intervals(seg)):
                x, y = self.interval(x, p)
                ys.append(np.asarray(y))
            ys.append(np.asarray(x[self.out_idx]).reshape(-1, 1))
            out.append(np.hstack(ys) + off[:, None])
        return out

    def full_x0(self, seg: SegmentData, estimated) -> np.ndarray:
        """The whole initial state of *seg*: the *estimated* entries, the rest from its guess."""
        x = np.array(seg.x0_guess, dtype=float)
        x[self.estimated_states] = np.asarray(estimated, dtype=float).ravel()
        return x

    def multiple_shooting(self):
        """``(nlp dict, w0, lbw, ubw, lbg, ubg, unpack)`` of the multiple-shooting NLP."""
        theta = ca.MX.sym("theta", len(self.free))
        off = ca.MX.sym("off", len(self.offsets))
        p = self.p_of(theta)
        offsets = self._offset_vector(off)
        w, w0, lbw, ubw = [theta, off], [], [], []
        w0 += [f.initial for f in self.free] + [0.0] * len(self.offsets)
        lbw += [f.lower for f in self.free] + [-np.inf] * len(self.offsets)
        ubw += [f.upper for f in self.free] + [np.inf] * len(self.offsets)
        rs, gs = [], []
        for seg in self.segments:
            n = self.n_intervals(seg)
            nodes = ca.MX.sym(f"nodes_{seg.label}", self.model.nx, n + 1)
            w.append(ca.vec(nodes))
            guess = np.tile(seg.x0_guess[:, None], (1, n + 1))
            for k, i in enumerate(self.out_idx):
                guess[i, :] = seg.y[k, ::self.ns]
            lo, hi = np.full_like(guess, -np.inf), np.full_like(guess, np.inf)
            for i, name in enumerate(self.model.state_names):
                if name in self.fixed_initial:
                    lo[i, 0] = hi[i, 0] = seg.x0_guess[i]
            w0 += list(guess.T.ravel())
            lbw += list(lo.T.ravel())
            ubw += list(hi.T.ravel())
            r, g = self._segment_residual(seg, nodes, p, offsets)
            rs.append(r)
            gs.append(ca.vec(g))
        r = ca.vertcat(*rs, self.prior_residual(theta))
        g = ca.vertcat(*gs)
        self.last_residual = r  # the residual vector of this NLP (Gauss-Newton works on it)
        nlp = {"x": ca.vertcat(*w), "f": 0.5 * ca.sumsqr(r), "g": g}
        return nlp, np.array(w0), np.array(lbw), np.array(ubw), np.zeros(g.shape[0]), np.zeros(g.shape[0])

    def unpack(self, w: np.ndarray):
        """``(theta, offsets, [x0 of each segment])`` of a multiple-shooting solution vector."""
        k = len(self.free)
        theta, off = w[:k], w[k:k + len(self.offsets)]
        k += len(self.offsets)
        x0s = []
        for seg in self.segments:
            n = self.n_intervals(seg)
            block = w[k:k + self.model.nx * (n + 1)].reshape(n + 1, self.model.nx)
            x0s.append(block[0].copy())
            k += self.model.nx * (n + 1)
        return theta, off, x0s
