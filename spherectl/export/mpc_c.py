"""The linear MPC as C: the condensed QP formed and solved by generated code, its data as ``const`` arrays.

**What is generated** (:func:`mpc_module`): ``<prefix>.h`` (the API: ``init``, ``step`` with an
optional preview of the horizon's references, ``reset``, and the state the caller owns),
``<prefix>.c`` (:class:`~spherectl.control.mpc.base.LinearMpc`'s step: stage references and targets,
the measured deviation, the fallback, the rate and torque clips, the conditional integration),
``<prefix>_qp.c`` (the QP: condensing and solver), ``<prefix>_internal.h`` (the schedule's
interpolation and the measurement mapping, shared with the LQR's module) and ``<prefix>_data.c``:
the LQR schedule and the prediction model (``Ad``, ``Bd``, the Riccati solution ``P`` and the
heading weight at every grid speed), the weights, limits and slack penalties.

**What is precomputed and what is not.** The Python route interpolates ``Ad``, ``Bd``, ``P`` and
``K`` at the *measured* forward speed and condenses the QP at that model every step
(:mod:`spherectl.control.mpc.condensed`): no condensed matrix belongs to a grid speed, so a table of
condensed matrices per grid speed would give a different QP between grid speeds (its Hessian is a
polynomial of degree ~2N in the interpolation weight, not linear). The export therefore keeps the
per-speed *model* tables as ``const`` data and condenses at run time with recursions that cost
O(N^2) operations (``Bd' M_(i+1) Acl^(i-j) Bd`` with the cost-to-go matrices ``M``: about 0.1
million multiply-adds at horizon 30) instead of the dense products.

**Which QP solver, and why not the two candidates as they are** (measured on the 400 QPs of
``tilt_limit_turn`` with ``controllers/mpc_cruise.toml``, 66 variables and 486 constraints each:
``python benchmarks/bench_export.py --solvers``):

* *CasADi's code generation of ``qrqp``* (or ``sqpmethod`` over it): qrqp factorises the sparse KKT
  system of all 486 rows with a sparse QR every iteration; on this dense problem an iteration took
  165 ms and it had not converged after 50 iterations (CasADi 3.8.2, the hardest of the QPs; on an
  easier one 1000 iterations took 50 s without converging). Rejected.
* *Linking the DAQP C library* (MIT, fetchable from the ``daqp`` sdist on PyPI): its solve is fast
  (38 us median, cold), but its setup turns the QP into a least-distance problem by forming
  ``A R^-1`` for *all* 486 rows (one million multiply-adds), and the Hessian changes every step with
  the measured speed: DAQP's own timer gives 490 us of setup a step (median), over twice the 200 us
  goal by itself; those rows need 253 KB of RAM in double precision on the target; and it allocates
  its workspace with ``malloc`` (a static workspace would have to copy the private layout of one
  pinned version).
* *Chosen*: DAQP's algorithm -- the dual active-set method on the least-distance problem (Goldfarb and
  Idnani 1983; Arnstrom, Bemporad and Axehill 2022) -- generated for this problem's structure: the
  least-distance row of a constraint is formed only when it enters the working set, every other row
  is checked by simulating the prediction (O(N), the rows are impulse responses), the working set's
  Gram matrix is an L D L' factor updated by one row at a time. Static memory (the caller's state),
  no recursion, libm only, the same warm start (the last working set), the same iteration limit
  (the design's ``max_iter``) and the same fallback to the LQR law. It solves the same QP as the
  Python route, whose solution is unique (the Hessian is positive definite), so the two agree to the
  solvers' tolerances: the Python route's DAQP now runs at primal tolerance
  :data:`~spherectl.control.mpc.condensed.PRIMAL_TOL` (1e-9); at DAQP's default 1e-6 the Python
  route's own torque was up to 6e-4 N m from the QP's solution.
"""

from __future__ import annotations

import math

import numpy as np

from .._version import __version__
from ..control import N_INPUTS, N_STATES, STATE_INDEX
from ..control.mpc import PRIMAL_TOL, CondensedQp, LinearMpc
from ..exceptions import ParameterError
from .ccode import CModule, c_array, c_number, render_template
from .lqr_c import schedule_data, schedule_values

__all__ = ["QP_TOLERANCES", "mpc_values", "mpc_module"]

QP_TOLERANCES: dict[str, dict[str, float]] = {
    "double": {"primal": PRIMAL_TOL, "dual": 1e-12, "singular": 1e-10},
    "single": {"primal": 1e-6, "dual": 1e-7, "singular": 1e-5},
}
"""The generated solver's tolerances by precision: ``primal`` the constraint violation accepted (the
Python route's DAQP setting in double precision), ``dual`` the multiplier below ``-dual`` that counts
as negative, ``singular`` the pivot of a working-set row (normalised) below which it is dependent.
In single precision a primal tolerance of 1e-5 let the float build's torque stray 0.040 N m from the
Python controller's against the tilt stop (``tilt_limit_turn``), 1e-6 0.0006 N m, with no more
iterations and no fallback (measured)."""


def _condensed(mpc: LinearMpc) -> CondensedQp:
    if not isinstance(mpc, LinearMpc) or mpc.route != "condensed":
        route = getattr(mpc, "route", None)
        raise ParameterError(f"controller {type(mpc).__name__} (route = {route!r}) cannot be exported: the C MPC is "
                             "the linear MPC's condensed QP (design file: kind = \"linear\", route = \"condensed\")")
    return CondensedQp(mpc, mpc.solver, iter_limit=mpc.max_iter, tail=mpc.constraint_tail)


def mpc_values(mpc: LinearMpc, *, prefix: str, design: str, source: str = "", description: str = "") -> dict:
    """The template placeholders of the MPC module."""
    qp = _condensed(mpc)
    values = schedule_values(mpc.table, prefix=prefix, design=design, source=source, description=description)
    n, tail = mpc.horizon, mpc.constraint_tail
    nsoft, nrate = len(qp.soft), len(qp.rate_rows)
    nz = qp.ns + N_INPUTS * n
    ncon = qp.ns + N_INPUTS * n + nrate * n + 2 * nsoft * (n + tail)
    q = mpc.schedule.designs[0].weights.Q
    h = STATE_INDEX["heading_error"]
    tol = QP_TOLERANCES
    values.update({
        "HORIZON": n, "TAIL": tail, "NS": qp.ns, "NV": N_INPUTS * n, "NZ": nz, "NCON": ncon,
        "NSOFT": nsoft, "NRATE": nrate, "NSOFT_DIM": max(1, nsoft), "NRATE_DIM": max(1, nrate),
        "NS_DIM": max(1, qp.ns), "MAX_ITER": mpc.max_iter,
        "HEADING_WEIGHT": c_number(math.sqrt(q[h, h] * mpc.sample_time)),
        "PRIMAL_TOL": c_number(tol["double"]["primal"]), "DUAL_TOL": c_number(tol["double"]["dual"]),
        "SING_TOL": c_number(tol["double"]["singular"]), "PRIMAL_TOL_SINGLE": c_number(tol["single"]["primal"]),
        "DUAL_TOL_SINGLE": c_number(tol["single"]["dual"]), "SING_TOL_SINGLE": c_number(tol["single"]["singular"]),
        "TAIL_TEXT": (f" (also on a {tail}-stage tail along the LQR's continuation)" if tail else ""),
        "STATE_KB": f"{_state_bytes(n, tail, qp.ns, ncon, nsoft) / 1024:.0f}",
    })
    return values


def _state_bytes(n: int, tail: int, ns: int, ncon: int, nsoft: int) -> int:
    """An estimate of sizeof(state) in double precision (the header's workspace), for its comment."""
    nz, nt = ns + N_INPUTS * n, n + tail
    reals = (100 + 20 + 20 + 100 + 1 + 20 * nt + 4 * n + 20 * n + 200 + (2 * n) ** 2 + 7 * nz + 10 + 20 * (n + 1)
             + 3 * n + 10 * (nt + 1) + 2 * n + 4 * ncon + nz * nz + nz * (nz - 1) // 2 + 5 * nz + 6 + 2 * nsoft)
    return 8 * reals + 4 * nz + nz + ncon + 4 * 2 * nz


def _data(mpc: LinearMpc, qp: CondensedQp, prefix: str, design: str) -> str:
    real = f"{prefix}_real"
    models = mpc.models
    ts = mpc.sample_time
    q, r = mpc.schedule.designs[0].weights.Q, mpc.schedule.designs[0].weights.R
    h = STATE_INDEX["heading_error"]
    qrest = q * ts
    qrest[h, :] = 0.0
    qrest[:, h] = 0.0
    lim = mpc.limits
    rate_step = [rv * ts if math.isfinite(rv) else -1.0 for rv in lim.torque_rate]
    eps = float(getattr(mpc, "eps", 1e-6))
    windup = [10.0 * eps * max(1.0, float(v)) for v in lim.torque]
    soft_state = [idx for _, idx, *_ in qp.soft] or [0]
    soft_bound = [lim.tightened(getattr(lim, f"{name}_deg")) for name, *_ in qp.soft] or [0.0]
    is_state = [0 if name == "lean" else 1 for name, *_ in qp.soft] or [0]
    if not np.all(np.isfinite(soft_bound)):
        raise ParameterError(f"soft limits {soft_bound} must be finite")  # pragma: no cover - CondensedQp skips inf
    ints = lambda name, vals, comment: (f"/* {comment} */\nconst int {name}[{len(vals)}] = {{"  # noqa: E731
                                        + ", ".join(str(int(v)) for v in vals) + "};\n")
    parts = [
        f"/* {prefix}_data.c -- the tables of the MPC \"{design}\" (generated by spherectl {__version__}; do not "
        "edit) */\n", f'#include "{prefix}_qp.h"\n', schedule_data(mpc.table, prefix),
        c_array(real, f"{prefix}_model_ad", models.Ad, comment="Ad at every grid speed (ZOH at the sample time)"),
        c_array(real, f"{prefix}_model_bd", models.Bd, comment="Bd at every grid speed"),
        c_array(real, f"{prefix}_model_p", models.P, comment="P, the discrete Riccati solution, at every grid speed"),
        c_array(real, f"{prefix}_model_hw", models.heading_weight, comment="1 where the heading is designed, 0 not"),
        c_array(real, f"{prefix}_qrest", qrest, comment="Q Ts without the heading row and column"),
        c_array(real, f"{prefix}_rd", r * ts, comment="R Ts [1/(N m)^2 s]"),
        c_array(real, f"{prefix}_torque_limit", lim.torque, comment="[N m] hard torque limits"),
        c_array(real, f"{prefix}_rate_step", rate_step, comment="[N m] torque change a sample allowed (-1: no limit)"),
        c_array(real, f"{prefix}_windup_tol", windup, comment="[N m] integrator's shortfall tolerance 10 eps max(1, limit)"),
        ints(f"{prefix}_rate_input", list(qp.rate_rows) or [0], "inputs with a rate limit"),
        ints(f"{prefix}_soft_state", soft_state, "design state of each softened limit"),
        c_array(real, f"{prefix}_soft_bound", soft_bound, comment="[rad] each softened limit, tightened by the margin"),
        ints(f"{prefix}_soft_is_state_limit", is_state, "1: a hard plant limit (tilt, pitch), 0: the lean"),
        c_array(real, f"{prefix}_slack_h", qp.h_slack if qp.ns else [1.0], comment="slack Hessian diagonal"),
        c_array(real, f"{prefix}_slack_g", qp.g_slack if qp.ns else [0.0], comment="slack linear cost"),
    ]
    return "\n".join(parts)


def mpc_module(mpc: LinearMpc, *, prefix: str, design: str, source: str = "", description: str = "") -> CModule:
    """The C module of the linear MPC *mpc* (module docstring).

    Raises
    ------
    ParameterError
        For a controller that is not a :class:`~spherectl.control.mpc.base.LinearMpc` on the condensed route.
    """
    qp = _condensed(mpc)
    if mpc.table.K_discrete.shape[1:] != (N_INPUTS, N_STATES):  # pragma: no cover - fixed by the design
        raise ParameterError("unexpected gain-table shape")
    values = mpc_values(mpc, prefix=prefix, design=design, source=source, description=description)
    return CModule("mpc", headers={f"{prefix}.h": render_template("mpc.h", values)},
                   sources={f"{prefix}_internal.h": render_template("internal.h", values),
                            f"{prefix}_qp.h": render_template("mpc_qp.h", values),
                            f"{prefix}.c": render_template("mpc.c", values),
                            f"{prefix}_qp.c": render_template("mpc_qp.c", values),
                            f"{prefix}_data.c": _data(mpc, qp, prefix, design)})
