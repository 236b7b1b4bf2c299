"""Kalman filters on a discrete model: the extended Kalman filter and its constant-gain (steady-state) variant.

Both run on any discrete model given as CasADi Functions ``f(z, u, p) -> z_next``, ``F, G =
df/dz, df/du`` and ``h(z, u, p) -> y``, ``H = dh/dz`` (the robot's are
:func:`~spherectl.estimation.model.estimator_model`; a linear model works too, which is how the
filter is tested against python-control's ``dlqe``).

**EKF** (:class:`ExtendedKalmanFilter`), one sample ``k``:

* update with ``y[k]`` (taken with the torques ``u[k-1]`` held): innovation ``nu = y - h(z, u)``,
  ``S = H P H' + R``, ``K = P H' S^-1``, ``z += K nu`` and the **Joseph form** ``P = (I - K H) P
  (I - K H)' + K R K'``, which keeps ``P`` symmetric and positive definite for any gain;
* predict with the torques ``u[k]``: ``z = f(z, u)``, ``P = F P F' + Q``.

**Push detection** (``inflation_quantile``, e.g. 0.999; ``None`` switches it off): an innovation whose
NIS exceeds that chi-square quantile means an impulse the model does not know hit the robot (a push, a
bump) since the last sample. The filter models it as what it is: the prior gets the covariance of an
unknown impulse ``J`` (zero mean, covariance ``Sigma_J``) entering through the jump's Jacobian ``B =
dz+/dJ`` (:func:`~spherectl.estimation.jump.impulse_jacobian`: ``M^-1 V'`` on the speeds, zero on the
angles and biases), ``P += B Sigma_J B'`` (the ``ekf_jump`` Function), and the update is redone. With a
``Sigma_J`` large against what one update resolves this is the generalized-likelihood-ratio estimate of
the jump (Willsky and Jones, *IEEE Trans. Automatic Control* 21(1), 1976): the update estimates ``J``
from the innovation and leaves its covariance in ``P``, so the speeds and their variance follow the push
instead of folding it into the bias states. The jump is kept when the impulse explains the innovation:
the NIS of the jumped update must fall below the first by more than the same quantile of chi-square with
``nj`` = 2 degrees of freedom (the generalized likelihood ratio of a jump along ``B``, asymptotically
chi-square with ``nj`` dof when there is none). A detection that no impulse explains -- a wrong model, as
in the mismatch scenario, or a sensor glitch -- is the manoeuvre of Bar-Shalom, Li and Kirubarajan
(*Estimation with Applications to Tracking and Navigation*, 2001, ch. 11): the prior covariance of the
rates (``inflate``) is scaled by ``NIS / m`` instead and the update redone (``rejected`` counts them,
``inflations`` the pushes). Each update is tested on its own (a second push at the next sample is
detected again; at the 0.999 quantile 0.1 % of the updates of an undisturbed robot pass the first test).

The update and the predict are each one CasADi Function (``ekf_update``, ``ekf_predict``), and
``ekf_step`` is both in one, which :func:`compile_filter` turns into C.
NEES ``e' P^-1 e`` and NIS ``nu' S^-1 nu`` are what the consistency tests check.

**Steady-state filter** (:class:`SteadyStateFilter`): the same nonlinear prediction and measurement
function, with a constant gain ``K(v)`` from the discrete algebraic Riccati equation of the
linearised model at each straight-rolling operating point of a design, interpolated linearly in the
estimated forward speed like the LQR's gains (:func:`steady_gain_table`). States that are not
detectable (the heading without a compass) are left out of the Riccati equation: their rows of
``K`` are zero, so they are dead-reckoned from the estimated rates.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import scipy.linalg
import scipy.special

from ..model.codegen import compile_functions
from ..model.mechanics import ldl_solve

__all__ = ["ekf_functions", "joseph_covariance", "ExtendedKalmanFilter", "SteadyStateFilter", "kalman_gain",
           "compile_filter", "BufferedEkfStep", "chi2_quantile"]


def ekf_functions(step: ca.Function, step_jacobian: ca.Function, measure: ca.Function,
                  measure_jacobian: ca.Function, step_noise: ca.Function | None = None, *,
                  jump_jacobian: ca.Function | None = None) -> dict[str, ca.Function]:
    """The Functions ``ekf_update(z, P, y, u, p, R) -> (z, P, nu, S, nis)``, ``ekf_predict(z, P, u, p,
    Q) -> (z, P)`` and ``ekf_step(z, P, y, u_prev, u, p, Q, R) -> (z, P, z_post, P_post, nu, S)``
    (the two in a row) of the model Functions (module docstring); with *jump_jacobian* ``(z, p) -> B``
    also ``ekf_jump(z, P, p, Sigma_J) -> P + B Sigma_J B'``, the prior of a detected push. (CasADi
    compares I/O names without case, so the covariance ``P`` is named ``covariance`` beside the
    parameters ``p``.) *step_noise* ``(z, u, p) -> Qz``: a process noise that depends on the state, added
    to ``Q`` in the prediction (the encoders' quantisation states, :mod:`spherectl.estimation.model`).

    How they are evaluated (the same mathematics as the module docstring's, to rounding):

    * each is one **SX graph** (straight-line scalar code) when its model Functions are SX Functions
      (the robot's, except the ``"exact"`` transition Jacobian, an MX graph of model calls: then the
      prediction is an MX graph too). In an SX graph the model Functions are inlined and merged
      (``casadi.cse``): ``h`` shares every operation with ``H`` at the same point (the prior with
      ``u[k-1]``), ``f``'s first Runge-Kutta stage with ``F`` (the posterior with ``u[k]``); the
      structural zeros of ``H`` and ``F`` (the biases' identity block, the heading's columns) drop
      out of the products.
    * the **gain** from ``S K' = H P`` by a symbolic ``L D L'`` factorisation of the symmetric positive
      definite ``S`` (:func:`~spherectl.model.mechanics.ldl_solve`; CasADi's QR in an MX graph);
    * the **Joseph form** ``P+ = (I - K H) P (I - K H)' + K R K'`` multiplied out with ``U = H P``
      and ``S = H P H' + R`` (which the gain needs anyway): ``P+ = P - K U - (U' - K S) K'``. This is
      Joseph's covariance for *any* gain -- nothing assumes ``K`` optimal -- and keeps what the form is
      chosen for: the error of a gain ``K + dK`` enters ``P+`` only at second order (the factor ``U'
      - K S`` is the residual of the gain's equation, zero to rounding at the computed ``K``, and is
      kept, not dropped as the short form ``P - K U`` drops it), symmetry by construction. It needs
      no ``nz x nz x nz`` product: about a third of the multiplications of the product form;
    * the symmetric results ``S``, ``P+`` and ``F P F' + Q`` are computed on their **lower
      triangle** and mirrored (in an SX graph the upper triangle is never evaluated).

    ``benchmarks/bench_export_ekf.py`` counts the operations of the SX graphs
    (``benchmarks/m4f.py``)."""
    nz = step.size1_in(0)
    nu_ = step.size1_in(1)
    ny = measure.size1_out(0)
    npar = step.size1_in(2)

    def graph(*functions):
        return ca.SX if all(fn.is_a("SXFunction") for fn in functions) else ca.MX

    sym = graph(measure, measure_jacobian)
    z, P, y = sym.sym("z", nz), sym.sym("P", nz, nz), sym.sym("y", ny)
    u, p, R = sym.sym("u", nu_), sym.sym("p", npar), sym.sym("R", ny, ny)
    H = measure_jacobian(z, u, p)
    innovation = y - measure(z, u, p)
    U = H @ P
    S = _lower_mirrored(U @ H.T + R)
    solve = ldl_solve if sym is ca.SX else (lambda A, b: ca.solve(A, b, "qr"))  # "qr": CasADi's sparse QR, generates C
    K = solve(S, U).T
    P_post = joseph_covariance(P, K, U, S)
    nis = innovation.T @ solve(S, innovation)
    outs = [ca.densify(o) for o in (z + K @ innovation, P_post, innovation, S, nis)]
    update = ca.Function("ekf_update", [z, P, y, u, p, R], ca.cse(outs) if sym is ca.SX else outs,
                         ["z", "covariance", "y", "u", "p", "R"],
                         ["z_post", "covariance_post", "innovation", "S", "nis"])

    sym = graph(step, step_jacobian, *([] if step_noise is None else [step_noise]))
    z, P, u, p, Q = sym.sym("z", nz), sym.sym("P", nz, nz), sym.sym("u", nu_), sym.sym("p", npar), sym.sym("Q", nz, nz)
    F = step_jacobian(z, u, p)[0]
    Qz = Q if step_noise is None else Q + step_noise(z, u, p)
    outs = [ca.densify(o) for o in (step(z, u, p), _lower_mirrored(F @ P @ F.T + Qz))]
    predict = ca.Function("ekf_predict", [z, P, u, p, Q], ca.cse(outs) if sym is ca.SX else outs,
                          ["z", "covariance", "u", "p", "Q"], ["z_next", "covariance_next"])

    z, P, y = ca.MX.sym("z", nz), ca.MX.sym("P", nz, nz), ca.MX.sym("y", ny)
    u_prev, u, p = ca.MX.sym("u_prev", nu_), ca.MX.sym("u", nu_), ca.MX.sym("p", npar)
    Q, R = ca.MX.sym("Q", nz, nz), ca.MX.sym("R", ny, ny)
    z_post, P_post, innovation, S, _ = update(z, P, y, u_prev, p, R)
    z_next, P_next = predict(z_post, P_post, u, p, Q)
    functions = {
        "ekf_update": update,
        "ekf_predict": predict,
        "ekf_step": ca.Function("ekf_step", [z, P, y, u_prev, u, p, Q, R],
                                [z_next, P_next, z_post, P_post, innovation, S],
                                ["z", "covariance", "y", "u_prev", "u", "p", "Q", "R"],
                                ["z_next", "covariance_next", "z_post", "covariance_post", "innovation", "S"]),
    }
    if jump_jacobian is not None:
        functions["ekf_jump"] = _jump_function(jump_jacobian, nz)
    return functions


def _jump_function(jump_jacobian: ca.Function, nz: int) -> ca.Function:
    """``ekf_jump(z, P, p, Sigma_J) -> P + B Sigma_J B'`` with ``B = jump_jacobian(z, p)`` (nz x nj)."""
    sym = ca.SX if jump_jacobian.is_a("SXFunction") else ca.MX
    nj, npar = jump_jacobian.size2_out(0), jump_jacobian.size1_in(1)
    z, P, p, sigma = sym.sym("z", nz), sym.sym("P", nz, nz), sym.sym("p", npar), sym.sym("Sigma_J", nj, nj)
    B = jump_jacobian(z, p)
    out = ca.densify(_lower_mirrored(P + B @ sigma @ B.T))
    return ca.Function("ekf_jump", [z, P, p, sigma], [ca.cse(out) if sym is ca.SX else out],
                       ["z", "covariance", "p", "Sigma_J"], ["covariance_jumped"])


def joseph_covariance(P, K, U, S):
    """Joseph's posterior covariance ``(I - K H) P (I - K H)' + K R K'`` of the prior *P* and any gain *K*,
    from ``U = H P`` and ``S = H P H' + R``, multiplied out (:func:`ekf_functions`): ``P - K U - (U' - K S)
    K'``, its lower triangle mirrored. CasADi matrices (``DM``, ``SX``, ``MX``) in, the same kind out."""
    return _lower_mirrored(P - K @ U - (U.T - K @ S) @ K.T)


def _lower_mirrored(X):
    """The symmetric matrix of *X*'s lower triangle (an SX graph never evaluates the upper one)."""
    return ca.tril(X) + ca.tril(X, False).T


def compile_filter(functions: dict[str, ca.Function], *, name: str = "ekf",
                   flags: tuple[str, ...] = ("-O2",)) -> dict[str, ca.Function]:
    """The Functions of :func:`ekf_functions` compiled to C (cached shared library,
    :func:`~spherectl.model.codegen.compile_functions`)."""
    loaded, _, _ = compile_functions(list(functions.values()), name=name, flags=flags)
    return loaded


class BufferedEkfStep:
    """One ``ekf_step`` call on preallocated arrays (CasADi's ``Function.buffer``), without the
    conversion of numpy arguments that a plain call pays (about 45 us for this many inputs).

    Parameters
    ----------
    step : casadi.Function
        ``ekf_step`` of :func:`ekf_functions`, compiled (:func:`compile_filter`) or not.
    params, Q, R : array
        Fixed for the object's lifetime.

    Load the inputs into :attr:`z`, :attr:`P`, :attr:`y`, :attr:`u_prev`, :attr:`u` (in place) and call;
    the results are in :attr:`z_next` and :attr:`P_next`.
    """

    def __init__(self, step: ca.Function, params, Q, R):
        nz, ny = step.size1_in(0), step.size1_in(2)
        nu = step.size1_in(3)
        self.z, self.y = np.zeros(nz), np.zeros(ny)
        self.P = np.zeros((nz, nz), order="F")
        self.u_prev, self.u = np.zeros(nu), np.zeros(nu)
        self.p = np.asarray(params, dtype=float).ravel().copy()
        self.Q = np.asfortranarray(np.asarray(Q, dtype=float))
        self.R = np.asfortranarray(np.asarray(R, dtype=float))
        self.z_next, self.P_next = np.zeros(nz), np.zeros((nz, nz), order="F")
        self.z_post, self.P_post = np.zeros(nz), np.zeros((nz, nz), order="F")
        self.innovation, self.S = np.zeros(ny), np.zeros((ny, ny), order="F")
        self._buf, self._eval = step.buffer()
        for i, arr in enumerate((self.z, self.P, self.y, self.u_prev, self.u, self.p, self.Q, self.R)):
            self._buf.set_arg(i, memoryview(arr.reshape(-1, order="F")))
        for i, arr in enumerate((self.z_next, self.P_next, self.z_post, self.P_post, self.innovation, self.S)):
            self._buf.set_res(i, memoryview(arr.reshape(-1, order="F")))

    def __call__(self) -> None:
        """Evaluate the step on the loaded inputs."""
        self._eval()


class ExtendedKalmanFilter:
    """The EKF of the module docstring on the Functions of :func:`ekf_functions`.

    Parameters
    ----------
    functions : dict
        From :func:`ekf_functions` (or :func:`compile_filter`).
    params : array
        The model parameter vector ``p``.
    Q, R : array
        Process (per step) and measurement covariances.
    inflation_quantile : float or None
        Push detection (module docstring); ``None``: off.
    impulse_covariance : array, optional
        ``Sigma_J`` (nj x nj) of the unknown impulse of a detected push; needed with detection, and then
        *functions* must hold ``ekf_jump`` (:func:`ekf_functions` with a ``jump_jacobian``).
    inflate : sequence of int, optional
        The states whose prior covariance a detection that is not a push scales by NIS/m (default all; the
        robot's: the rates). Leave out states no sensor sees (the heading): their inflated variance would
        never come down again.
    """

    def __init__(self, functions: dict[str, ca.Function], params, Q, R, *, inflation_quantile: float | None = None,
                 impulse_covariance=None, inflate=None):
        self.p = np.asarray(params, dtype=float).ravel()
        self.Q = np.asarray(Q, dtype=float)
        self.R = np.asarray(R, dtype=float)
        self.z = np.zeros(self.Q.shape[0])
        self.P = np.eye(self.Q.shape[0])
        self.innovation = np.zeros(self.R.shape[0])
        self.S = np.array(self.R)
        self._nis = 0.0
        self.threshold = (math.inf if inflation_quantile is None
                          else chi2_quantile(inflation_quantile, self.R.shape[0]))
        self.inflations = 0
        self.rejected = 0
        n = self.Q.shape[0]
        self._select = np.zeros((n, n))
        idx = list(range(n)) if inflate is None else list(inflate)
        self._select[idx, idx] = 1.0
        self._jump = None
        if inflation_quantile is not None:
            if "ekf_jump" not in functions or impulse_covariance is None:
                raise ValueError("push detection (inflation_quantile) needs the ekf_jump Function and an "
                                 "impulse_covariance (ekf_functions with a jump_jacobian)")
            self._jump = _Buffered(functions["ekf_jump"])
            self.impulse_covariance = np.asarray(impulse_covariance, dtype=float)
            self.jump_threshold = chi2_quantile(inflation_quantile, self.impulse_covariance.shape[0])
        # each Function called on preallocated arrays (Function.buffer): a plain call with numpy arguments
        # converts every argument and result, about 250 us per call, more than the compiled step itself
        self._update = _Buffered(functions["ekf_update"])
        self._predict = _Buffered(functions["ekf_predict"])

    def reset(self, z0, P0) -> None:
        """Start from the estimate *z0* with covariance *P0*."""
        self.z = np.asarray(z0, dtype=float).ravel().copy()
        self.P = np.asarray(P0, dtype=float).copy()

    def update(self, y, u_prev) -> None:
        """Fuse the measurement *y* taken with the torques *u_prev* held."""
        up = self._update
        z, P, y_in, u_in, p, R = up.args
        z[:], P[:], y_in[:], u_in[:], p[:], R[:] = self.z, self.P, np.ravel(y), np.ravel(u_prev), self.p, self.R
        up()
        nis = float(up.res[4][0])
        if nis > self.threshold:  # a push? the prior gets the unknown impulse's covariance B Sigma_J B'
            jump = self._jump
            jz, jP, jp, js = jump.args
            jz[:], jP[:], jp[:], js[:] = self.z, self.P, self.p, self.impulse_covariance
            jump()
            P[:] = jump.res[0]
            up()
            if nis - float(up.res[4][0]) > self.jump_threshold:  # the impulse explains the innovation: a push
                self.inflations += 1
            else:  # it does not: a model error the filter does not know, its rates' prior scaled by NIS/m
                self.rejected += 1
                P[:] = self.P + (nis / self.R.shape[0] - 1.0) * (self._select @ self.P @ self._select)
                up()
        self.z, self.P = up.res[0].copy(), up.res[1].copy()
        self.innovation, self.S = up.res[2].copy(), up.res[3].copy()
        self._nis = float(up.res[4][0])

    def predict(self, u) -> None:
        """Propagate one sample with the torques *u*."""
        pr = self._predict
        z, P, u_in, p, Q = pr.args
        z[:], P[:], u_in[:], p[:], Q[:] = self.z, self.P, np.ravel(u), self.p, self.Q
        pr()
        self.z, self.P = pr.res[0].copy(), pr.res[1].copy()

    def nis(self) -> float:
        """Normalised innovation squared ``nu' S^-1 nu`` of the last update (the update Function's own, the
        number the push detection compares, in Python as in the exported C)."""
        return self._nis


def kalman_gain(F, H, Q, R, *, keep=None) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state gain ``K`` (filtered form, ``z += K (y - h)``) and prior covariance ``P`` of the
    discrete model ``(F, H)`` with noises ``Q, R``, from the discrete algebraic Riccati equation.

    *keep* lists the state indices to include (the others are left out of the Riccati equation and
    get zero rows in ``K``: undetectable states such as the heading). Raises ``ValueError`` naming the
    problem when the kept system is not detectable."""
    F, H, Q, R = (np.asarray(a, dtype=float) for a in (F, H, Q, R))
    n = F.shape[0]
    keep = list(range(n)) if keep is None else list(keep)
    Fk, Hk, Qk = F[np.ix_(keep, keep)], H[:, keep], Q[np.ix_(keep, keep)]
    try:
        Pk = scipy.linalg.solve_discrete_are(Fk.T, Hk.T, Qk, R)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise ValueError(f"no steady-state Kalman gain: the kept states are not detectable ({exc})") from None
    Kk = Pk @ Hk.T @ np.linalg.inv(Hk @ Pk @ Hk.T + R)
    K = np.zeros((n, H.shape[0]))
    K[keep, :] = Kk
    P = np.zeros((n, n))
    P[np.ix_(keep, keep)] = Pk
    return K, P


class SteadyStateFilter:
    """The constant-gain filter of the module docstring.

    Parameters
    ----------
    step, measure : casadi.Function
        ``f(z, u, p)`` and ``h(z, u, p)``.
    params : array
    speeds : array
        [m/s] the grid of the gain table, increasing.
    gains : array
        ``(len(speeds), nz, ny)`` gains :func:`kalman_gain` at each speed.
    speed_of : callable
        ``z -> forward speed`` [m/s] of an estimate, the scheduling variable.
    """

    def __init__(self, step: ca.Function, measure: ca.Function, params, speeds, gains, speed_of):
        self._step, self._measure = step, measure
        self.p = np.asarray(params, dtype=float).ravel()
        self.speeds = np.asarray(speeds, dtype=float)
        self.gains = np.asarray(gains, dtype=float)
        self._speed_of = speed_of
        self.z = np.zeros(self.gains.shape[1])
        self.innovation = np.zeros(self.gains.shape[2])

    def reset(self, z0, P0=None) -> None:
        """Start from *z0* (a covariance is accepted and ignored: the gain is fixed)."""
        self.z = np.asarray(z0, dtype=float).ravel().copy()

    def gain(self, speed: float) -> np.ndarray:
        """``K(v)``: linear interpolation in the table, held beyond its ends."""
        v = float(np.clip(abs(speed), self.speeds[0], self.speeds[-1]))
        j = int(np.clip(np.searchsorted(self.speeds, v) - 1, 0, len(self.speeds) - 2))
        w = (v - self.speeds[j]) / (self.speeds[j + 1] - self.speeds[j])
        return (1.0 - w) * self.gains[j] + w * self.gains[j + 1]

    def update(self, y, u_prev) -> None:
        """Correct the estimate with *y* (taken with *u_prev* held)."""
        self.innovation = np.asarray(y, dtype=float) - np.asarray(self._measure(self.z, u_prev, self.p)).ravel()
        self.z = self.z + self.gain(self._speed_of(self.z)) @ self.innovation

    def predict(self, u) -> None:
        """Propagate one sample with *u*."""
        self.z = np.asarray(self._step(self.z, np.asarray(u, dtype=float), self.p)).ravel()


class _Buffered:
    """A Function evaluated on preallocated arrays (``casadi.Function.buffer``): :attr:`args` and
    :attr:`res` are numpy arrays (vectors, or column-major matrices) bound to its inputs and dense
    outputs; load :attr:`args` in place and call."""

    def __init__(self, fn: ca.Function):
        def array(shape):
            rows, cols = shape
            return np.zeros(rows) if cols == 1 else np.zeros((rows, cols), order="F")

        self.args = [array(fn.size_in(i)) for i in range(fn.n_in())]
        self.res = [array(fn.size_out(i)) for i in range(fn.n_out())]
        for i in range(fn.n_out()):
            if not fn.sparsity_out(i).is_dense():
                raise ValueError(f"{fn.name()}: output {fn.name_out(i)!r} is not dense (ekf_functions densifies them)")
        self._buf, self._eval = fn.buffer()
        for i, arr in enumerate(self.args):
            self._buf.set_arg(i, memoryview(arr.reshape(-1, order="F")))
        for i, arr in enumerate(self.res):
            self._buf.set_res(i, memoryview(arr.reshape(-1, order="F")))

    def __call__(self) -> None:
        self._eval()



def chi2_quantile(q, df):
    """The chi-square distribution's quantile function, ``scipy.stats.chi2.ppf(q, df)`` for ``0 <= q <= 1``
    and ``df > 0``, as scipy.stats computes it (``2 gammaincinv(df / 2, q)``: the same numbers, checked
    for 1 to 2600 degrees of freedom), without importing scipy.stats (0.85 s) into every process that
    gates a filter's innovation or bounds a NEES. A float for scalar arguments, else an array."""
    out = 2.0 * scipy.special.gammaincinv(np.asarray(df, dtype=float) / 2.0, np.asarray(q, dtype=float))
    return float(out) if np.ndim(out) == 0 else out
