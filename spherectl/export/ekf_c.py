"""The extended Kalman filter of a design's ``[estimator]`` table as C, and its ctypes loader.

:func:`estimator_modules` builds the design's filter exactly as the output-feedback runs do
(:func:`~spherectl.estimation.design.build_filter` on the design's parameters and sample time) and
writes two modules of the exported library:

* ``estimator``: CasADi's ``CodeGenerator`` output (:func:`~spherectl.export.ccode.casadi_module`)
  of the filter's own Functions ``ekf_update`` and ``ekf_predict``
  (:func:`~spherectl.estimation.filters.ekf_functions`), renamed into the library's namespace
  (``<prefix>_cs_update``, ``<prefix>_cs_predict``) with dense outputs (:data:`EKF_FUNCTIONS`);
* ``ekf``: ``<prefix>_ekf.h`` (the documented API: ``init``, ``reset``, ``update``, ``predict``,
  ``step``) and ``<prefix>_ekf.c``: the noise covariances, the parameters and the initial state
  and covariance as ``const`` arrays, static work arrays sized from the Functions' ``sz_arg``,
  ``sz_res``, ``sz_iw``, ``sz_w`` (nothing is allocated), and the push detection of
  :class:`~spherectl.estimation.filters.ExtendedKalmanFilter` (NIS against its chi-square quantile; on a
  detection the prior gets the unknown impulse's covariance ``P + B Sigma_J B'`` from the generated
  ``ekf_jump`` Function, ``<prefix>_cs_jump``, called only then, and the update is redone, kept when the
  impulse explains the innovation, else redone with the rates' prior scaled by NIS/m).

The constant-gain filter (``kind = "steady"``, :class:`~spherectl.estimation.filters.SteadyStateFilter`)
is exported with the same API: CasADi's code of the measurement and prediction Functions
(``<prefix>_cs_measure``, ``<prefix>_cs_f``) and its gain table as ``const`` arrays, interpolated in
the estimated forward speed (``templates/steady.c``); no covariance.

:class:`ExportedEkf` loads a built library through ctypes with the same ``reset``, ``update``,
``predict`` as the Python filter, and :class:`ExportedOutputFeedback` its ``<prefix>_of_step`` (the LQR
on the estimate), for the software-in-the-loop tests.
"""

from __future__ import annotations

import ctypes

import casadi as ca
import numpy as np

from .._version import __version__
from ..estimation.config import EstimatorConfig
from ..estimation.design import build_filter, impulse_covariance
from ..estimation.filters import ekf_functions
from ..estimation.jump import impulse_jacobian
from ..estimation.model import RATE_STATES
from ..estimation.noise import sample_schedule
from ..control import Reference
from ..model.params import RobotParams
from .ccode import CModule, c_array, c_identifier, c_number, casadi_module, render_template

__all__ = ["estimator_modules", "ExportedEkf", "ExportedOutputFeedback", "EKF_FUNCTIONS"]

EKF_FUNCTIONS: tuple[str, ...] = ("ekf_update", "ekf_predict")
"""The filter Functions generated as C (``<prefix>_cs_update``, ``<prefix>_cs_predict``; with push
detection also ``ekf_jump`` as ``<prefix>_cs_jump``). The C
``<prefix>_ekf_step`` is the two in a row: the fused ``ekf_step`` Function computes the same, but
generated beside them it doubled the code (about 600 kB more on the host) for no time saved, and
the output-feedback loop needs the update and the prediction apart (the torques come between)."""


def _renamed(fn: ca.Function, name: str) -> ca.Function:
    """*fn* under *name*, every output dense (the C API has full column-major arrays)."""
    args = fn.mx_in()
    outs = [ca.densify(o) for o in fn.call(args)]
    return ca.Function(name, args, outs, fn.name_in(), fn.name_out())


EKF_WHAT = """ * WHAT IT COMPUTES: exactly spherectl.estimation.filters.ExtendedKalmanFilter on the discrete
 * estimator model of spherectl.estimation.model (tested to 1e-9 against it over a logged run of the
 * nonlinear simulation). The model, its Jacobians, the update and the prediction are CasADi's own
 * generated code (@PREFIX@_estimator.c) of the very Functions the Python filter evaluates
 * (ekf_update and ekf_predict of spherectl.estimation.filters.ekf_functions; @PREFIX@_ekf_step is
 * the two in a row, as the fused Function ekf_step computes them). Every
 * @SAMPLE_TIME@ s:
 *
 *   update with y[k] (taken with the torques u[k-1] held):  nu = y - h(z, u[k-1]),
 *       S = H P H' + R,  K = P H' S^-1,  z += K nu,
 *       P = (I - K H) P (I - K H)' + K R K'                     (Joseph form)
 *     push detection: if NIS = nu' S^-1 nu > @THRESHOLD@ (chi-square @QUANTILE@ quantile, @NY@ dof)
 *     an unknown horizontal impulse J at the shell centre is assumed: P += B Sigma_J B' (B = dz+/dJ,
 *     Sigma_J = (@IMPULSE_SIGMA@ N s)^2 I) and the update redone; kept when the impulse explains the
 *     innovation (the NIS falls by more than the chi-square @QUANTILE@ quantile of 2 dof), else the
 *     update is redone with the rates' prior covariance scaled by NIS/@NY@ (a model error);
 *   predict with the torques u[k]:  z = f(z, u[k]),  P = F P F' + Q   (RK4 over @SAMPLE_TIME@ s).
 *
"""
STEADY_WHAT = """ * WHAT IT COMPUTES: exactly spherectl.estimation.filters.SteadyStateFilter (the constant-gain filter,
 * [estimator] kind = "steady") on the discrete estimator model of spherectl.estimation.model; the
 * model and the measurement function are CasADi's generated code (@PREFIX@_estimator.c) of the very
 * Functions the Python filter evaluates. Every @SAMPLE_TIME@ s:
 *
 *   update with y[k] (taken with the torques u[k-1] held):  nu = y - h(z, u[k-1]),  z += K(v) nu,
 *     K(v) the steady-state Kalman gain of the linearised model at straight rolling, linear in the
 *     estimated forward speed |v| over the grid @GRID@ m/s (held beyond its ends), the heading's rows 0;
 *   predict with the torques u[k]:  z = f(z, u[k])   (RK4 over @SAMPLE_TIME@ s).
 *   No covariance: P keeps P0, nis is 0.
 *
"""
OF_DECL = """/* The output-feedback law (the @CONTROLLER@ on the estimate), one call per controller sample, as
 * spherectl.estimation.loop.OutputFeedback around the Python @CONTROLLER@: fuse y (NULL when no measurement
 * arrived at this sample: a sensor slower than the controller, or the first @UPREFIX@_EKF_DELAY samples) taken
 * @UPREFIX@_EKF_DELAY samples ago with the torques held then (ekf->u_last); predict the estimate to now
 * with the torques sent since (ekf->pending: the latency compensation); @PREFIX@_step_estimate on it;
 * then predict the filter one sample with the torques of its own time.@PREVIEW_DOC@ Returns the controller's
 * code (@UPREFIX@_OK@FALLBACK_DOC@), its negative code (torques 0, filter updated but not predicted) or the
 * filter's @UPREFIX@_EKF_ERROR_* (torques 0). */
int @PREFIX@_of_step(@PREFIX@_ekf_state *ekf, @PREFIX@_state *ctrl, @PREFIX@_real t, const @PREFIX@_real *y,
                     const @PREFIX@_reference *ref,@PREVIEW_PARAM@ @PREFIX@_real torque[2]);

"""
OF_USE = """ *   or the whole output-feedback law (@CONTROLLER@ on the estimate) in one call:
 *       @PREFIX@_of_step(&ekf, &ctrl, t, y, &ref,@PREVIEW_USE@ torque);
"""
OF_DEF = """
#if @UPREFIX@_EKF_DELAY > 0
/* z_next = f(z, u): the estimate alone predicted one sample (the latency compensation needs no covariance) */
static int predict_state(const @PREFIX@_real *z, const @PREFIX@_real *u, @PREFIX@_real *z_next)
{
    work_arg[0] = z; work_arg[1] = u; work_arg[2] = @PREFIX@_ekf_params;
    work_res[0] = z_next;
    if (@PREFIX@_cs_f(work_arg, work_res, work_iw, work_w, 0)) return 1;
    return !finite_all(z_next, NZ);
}
#endif

int @PREFIX@_of_step(@PREFIX@_ekf_state *ekf, @PREFIX@_state *ctrl, @PREFIX@_real t, const @PREFIX@_real *y,
                     const @PREFIX@_reference *ref,@PREVIEW_PARAM@ @PREFIX@_real torque[2])
{
    @PREFIX@_real u_prev[2], z_now[NZ];
    int code, predicted;
#if @UPREFIX@_EKF_DELAY > 0
    unsigned int j;
#endif
    torque[0] = torque[1] = 0;
    if (y != NULL) {  /* the measurement taken @UPREFIX@_EKF_DELAY samples ago, with the torques held then */
        u_prev[0] = ekf->u_last[0];
        u_prev[1] = ekf->u_last[1];
        code = @PREFIX@_ekf_update(ekf, y, u_prev);
        if (code != @UPREFIX@_EKF_OK) return code;
    }
    memcpy(z_now, ekf->z, sizeof z_now);
#if @UPREFIX@_EKF_DELAY > 0
    for (j = 0; j < ekf->n_pending; ++j) {  /* to now, with the torques sent since */
        @PREFIX@_real z_next[NZ];
        if (predict_state(z_now, ekf->pending[j], z_next)) return @UPREFIX@_EKF_ERROR_NUMERIC;
        memcpy(z_now, z_next, sizeof z_now);
    }
#endif
    code = @PREFIX@_step_estimate(ctrl, t, z_now, ref,@PREVIEW_ARG@ torque);
    if (code < 0) return code;
    ekf->pending[ekf->n_pending][0] = torque[0];
    ekf->pending[ekf->n_pending][1] = torque[1];
    ekf->n_pending += 1;
    if (ekf->n_pending > @UPREFIX@_EKF_DELAY) {  /* the filter one sample on, with the torques of its time */
        predicted = @PREFIX@_ekf_predict(ekf, ekf->pending[0]);
        if (predicted != @UPREFIX@_EKF_OK) {
            ekf->n_pending -= 1;
            torque[0] = torque[1] = 0;
            return predicted;
        }
#if @UPREFIX@_EKF_DELAY > 0
        for (j = 1; j < ekf->n_pending; ++j) {
            ekf->pending[j - 1][0] = ekf->pending[j][0];
            ekf->pending[j - 1][1] = ekf->pending[j][1];
        }
#endif
        ekf->n_pending -= 1;
    }
    return code;
}
"""


def estimator_modules(config: EstimatorConfig, params: RobotParams, sample_time: float, *, prefix: str,
                      design: str, source: str = "", output_feedback: str | None = None,
                      speeds=(0.0, 1.0, 2.0, 3.0)) -> tuple[list[CModule], object, object]:
    """``(modules, filter, estimator_model)``: the C modules of the filter of *config* (module
    docstring) and the Python filter they compute; with *output_feedback* (``"lqr"`` or ``"mpc"``, the
    exported controller's kind) also ``<prefix>_of_step``, the controller on the estimate (the MPC's
    takes its preview of the reference too). *speeds* [m/s]: the grid of the constant-gain
    filter's table (``kind = "steady"``; the design's speeds, as the output-feedback runs use)."""
    prefix = c_identifier(prefix)
    steady = config.kind == "steady"
    flt, model = build_filter(params, config, sample_time, speeds=speeds)
    _, delay = sample_schedule(config.sensors, sample_time)
    if steady:
        cs = [_renamed(model.measure, f"{prefix}_cs_measure"), _renamed(model.step, f"{prefix}_cs_f")]
    else:
        functions = ekf_functions(model.step, model.step_jacobian, model.measure, model.measure_jacobian,
                                  model.step_noise, jump_jacobian=impulse_jacobian(model))
        detect = EKF_FUNCTIONS + (("ekf_jump",) if config.inflation_quantile is not None else ())
        cs = [_renamed(functions[name], f"{prefix}_cs_{name[4:]}") for name in detect]
        if delay and output_feedback:  # the latency compensation predicts the estimate alone
            cs.append(_renamed(model.step, f"{prefix}_cs_f"))
    sizes = [f.name() for f in cs]
    generated = casadi_module("estimator", cs, prefix=prefix)
    nz, ny = model.nz, len(model.measurement_names)
    z0 = np.zeros(nz)
    P0 = model.initial_covariance(config)
    real = f"{prefix}_real"
    Q = np.zeros((nz, nz)) if steady else flt.Q
    R = np.diag(config.sensors.measurement_variances()) if steady else flt.R
    quantile = None if steady else config.inflation_quantile
    jump = [] if quantile is None else ["static " + c_array(
        real, f"{prefix}_ekf_Sigma_J", impulse_covariance(config).reshape(-1, order="F"),
        comment="[N^2 s^2] Sigma_J, the covariance of a detected push's horizontal impulse, column-major")]
    table = jump if not steady else [
        c_array(real, f"{prefix}_ekf_speeds", flt.speeds, comment="[m/s] gain-table speeds"),
        c_array(real, f"{prefix}_ekf_gain", flt.gains, comment="K [speed][state][measurement]")]
    data = "\n".join(table + [
        c_array(real, f"{prefix}_ekf_params", flt.p, comment="robot parameters (RobotParams.to_vector), SI"),
        c_array(real, f"{prefix}_ekf_Q", Q.reshape(-1, order="F"), comment="process noise per step, column-major"),
        c_array(real, f"{prefix}_ekf_R", R.reshape(-1, order="F"), comment="measurement noise, column-major"),
        c_array(real, f"{prefix}_ekf_z0", z0, comment="initial estimate: upright at rest, zero biases"),
        c_array(real, f"{prefix}_ekf_P0", P0.reshape(-1, order="F"), comment="initial covariance, column-major"),
    ])
    values = {"PREFIX": prefix, "UPREFIX": prefix.upper(), "VERSION": __version__, "DESIGN": design,
              "SOURCE": source or "(in Python)", "SAMPLE_TIME": c_number(sample_time), "NZ": nz, "NY": ny,
              "NP": flt.p.size, "STATES": ", ".join(model.state_names),
              "MEASUREMENTS": ", ".join(model.measurement_names), "IMU_BODY": config.sensors.imu_body,
              "THRESHOLD": "inf" if quantile is None else f"{flt.threshold:.6g}",
              "QUANTILE": "(off)" if quantile is None else f"{quantile:g}",
              "THRESHOLD_C": c_number(flt.threshold if quantile is not None else 0.0),
              "TITLE": "constant-gain (steady-state) filter" if steady else "extended Kalman filter",
              "NG": len(flt.speeds) if steady else 0, "RADIUS": c_number(params.shell_radius),
              "I_AXLE": model.index("axle_rate"), "I_LEAN": model.index("lean"), "I_NORMAL": model.index("normal_rate"),
              "GRID": ", ".join(f"{v:g}" for v in getattr(flt, "speeds", ())),
              "DETECT": 0 if quantile is None else 1, "IMPULSE_SIGMA": f"{config.impulse_sigma:g}", "DATA": data,
              "JUMP_THRESHOLD_C": c_number(getattr(flt, "jump_threshold", 0.0)),
              "INFLATE": ", ".join("1" if name in RATE_STATES else "0" for name in model.state_names),
              "DELAY": delay, "LATENCY": c_number(config.sensors.latency)}
    for what in ("ARG", "RES", "IW", "W"):  # the work arrays: the largest need of the generated Functions
        expr = f"{sizes[0]}_SZ_{what}"
        for name in sizes[1:]:
            expr = f"MAX2({expr}, {name}_SZ_{what})"
        values[f"SZ_{what}"] = expr
    values["WHAT"] = (STEADY_WHAT if steady else EKF_WHAT).replace("@PREFIX@", prefix).replace(
        "@SAMPLE_TIME@", values["SAMPLE_TIME"]).replace("@GRID@", values["GRID"])
    for key in ("THRESHOLD", "QUANTILE", "NY", "IMPULSE_SIGMA"):
        values["WHAT"] = values["WHAT"].replace(f"@{key}@", str(values[key]))
    if output_feedback not in (None, "lqr", "mpc"):
        raise ValueError(f"output_feedback = {output_feedback!r} is not one of None, 'lqr', 'mpc'")
    mpc = output_feedback == "mpc"
    of_values = {"@CONTROLLER@": "MPC" if mpc else "LQR",
                 "@PREVIEW_PARAM@": "\n                     const @PREFIX@_reference *preview," if mpc else "",
                 "@PREVIEW_ARG@": " preview," if mpc else "", "@PREVIEW_USE@": " preview," if mpc else "",
                 "@PREVIEW_DOC@": (" `preview` as for @PREFIX@_step (NULL or the references of stages 1..N)."
                                   if mpc else ""),
                 "@FALLBACK_DOC@": ", @UPREFIX@_FALLBACK" if mpc else ""}
    for key, text in (("OF_DECL", OF_DECL), ("OF_USE", OF_USE), ("OF_DEF", OF_DEF)):
        if output_feedback is None:
            values[key] = ""
            continue
        for name, value in of_values.items():
            text = text.replace(name, value)
        values[key] = text.replace("@PREFIX@", prefix).replace("@UPREFIX@", prefix.upper()).replace("@NY@", str(ny))
    values["FILTER_COMMON"] = render_template("filter_common.c", values)
    ekf = CModule("ekf", headers={f"{prefix}_ekf.h": render_template("ekf.h", values)},
                  sources={f"{prefix}_ekf.c": render_template("steady.c" if steady else "ekf.c", values)})
    return [generated, ekf], flt, model


class ExportedEkf:
    """A built library's EKF through ctypes, with the Python filter's ``reset``, ``update``, ``predict``.

    Attributes ``z``, ``P``, ``innovation``, ``S`` (copies) and ``inflations`` after each call.
    """

    def __init__(self, library, prefix: str, nz: int, ny: int, *, precision: str = "double"):
        self.lib = library if isinstance(library, ctypes.CDLL) else ctypes.CDLL(str(library))
        self.prefix, self.nz, self.ny = prefix, nz, ny
        self._real = ctypes.c_double if precision == "double" else ctypes.c_float
        self._np_real = np.float64 if precision == "double" else np.float32
        size = getattr(self.lib, f"{prefix}_ekf_state_size")
        size.restype = ctypes.c_size_t
        self._state = ctypes.create_string_buffer(int(size()))
        self._reset = getattr(self.lib, f"{prefix}_ekf_reset")
        self._update = getattr(self.lib, f"{prefix}_ekf_update")
        self._predict = getattr(self.lib, f"{prefix}_ekf_predict")
        self._step = getattr(self.lib, f"{prefix}_ekf_step")
        for fn in (self._update, self._predict, self._step):
            fn.restype = ctypes.c_int
        getattr(self.lib, f"{prefix}_ekf_init")(self._state)

    def _arr(self, values) -> ctypes.Array:
        a = np.ascontiguousarray(np.asarray(values, dtype=float).reshape(-1, order="F"), dtype=self._np_real)
        return (self._real * a.size)(*a.tolist())

    def _view(self, offset: int, n: int) -> np.ndarray:
        item = ctypes.sizeof(self._real)
        return np.frombuffer(self._state, dtype=self._np_real, count=n, offset=offset * item).astype(float)

    @property
    def z(self) -> np.ndarray:
        """The filter's estimate (a copy of the C state)."""
        return self._view(0, self.nz)

    @property
    def P(self) -> np.ndarray:
        """Its covariance, nz x nz (a copy of the C state)."""
        return self._view(self.nz, self.nz * self.nz).reshape(self.nz, self.nz, order="F")

    @property
    def innovation(self) -> np.ndarray:
        """The last update's innovation ``y - h(z)``."""
        return self._view(self.nz + self.nz ** 2, self.ny)

    @property
    def S(self) -> np.ndarray:
        """The last update's innovation covariance, ny x ny."""
        return self._view(self.nz + self.nz ** 2 + self.ny, self.ny ** 2).reshape(self.ny, self.ny, order="F")

    def nis(self) -> float:
        """NIS of the last update (computed in C)."""
        return float(self._view(self.nz + self.nz ** 2 + self.ny + self.ny ** 2, 1)[0])

    def reset(self, z0=None, P0=None) -> None:
        """Restart from *z0*, *P0* (``None``: the design's)."""
        self._reset(self._state, None if z0 is None else self._arr(z0), None if P0 is None else self._arr(P0))

    def _check(self, code: int, what: str) -> None:
        if code != 0:
            raise RuntimeError(f"{self.prefix}_ekf_{what} returned {code}")

    def update(self, y, u_prev) -> None:
        """``<prefix>_ekf_update``."""
        self._check(self._update(self._state, self._arr(y), self._arr(u_prev)), "update")

    def predict(self, u) -> None:
        """``<prefix>_ekf_predict``."""
        self._check(self._predict(self._state, self._arr(u)), "predict")

    def step(self, y, u_prev, u) -> np.ndarray:
        """``<prefix>_ekf_step``: the posterior estimate (the state is then predicted)."""
        out = (self._real * self.nz)()
        self._check(self._step(self._state, self._arr(y), self._arr(u_prev), self._arr(u), out), "step")
        return np.array(out[:], dtype=float)


class ExportedOutputFeedback:
    """``<prefix>_of_step`` of a built library with an estimator: the exported controller (an
    :class:`~spherectl.export.sil.ExportedLqr` or :class:`~spherectl.export.sil.ExportedMpc`, for its state
    and reference struct) on the exported EKF (an :class:`ExportedEkf`), one call per sample with the
    sensors' measurement. For the MPC a :class:`~spherectl.control.mpc.base.PreviewReference` is handed
    over as its preview, as :class:`~spherectl.export.sil.ExportedMpc` does."""

    def __init__(self, ekf: ExportedEkf, controller):
        self.ekf, self.controller = ekf, controller
        self._of = getattr(ekf.lib, f"{ekf.prefix}_of_step")
        self._of.restype = ctypes.c_int
        self.torque = (ekf._real * 2)()
        self.codes: list[int] = []

    @property
    def lqr(self):
        """The wrapped controller (the name of the LQR-only version of this class)."""
        return self.controller

    def reset(self, z0=None, P0=None) -> None:
        """Reset the controller and start the filter at *z0*, *P0* (``None``: the design's)."""
        self.controller.reset()
        self.ekf.reset(z0, P0)
        self.codes.clear()

    def step(self, t: float, y, reference) -> np.ndarray:
        """Torques [N m] of one sample with the measurement *y* (``None``: none arrived at this sample)."""
        ref = Reference.parse(reference)
        args = [self.ekf._state, self.controller.state, self.ekf._real(float(t)), None if y is None else self.ekf._arr(y),
                ctypes.byref(self.controller.reference(ref))]
        if hasattr(self.controller, "preview_for"):  # the MPC
            args.append(self.controller.preview_for(t, ref))
        code = self._of(*args, self.torque)
        self.codes.append(code)
        if code < 0:
            raise RuntimeError(f"{self.ekf.prefix}_of_step returned {code}")
        return np.array(self.torque[:], dtype=float)
