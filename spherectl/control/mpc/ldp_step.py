"""One condensed-QP step for a single prediction model, in a few whole-array operations (issue 19).

:mod:`~spherectl.control.mpc.structured` gave the linear MPC's condensed QP its Hessian by a
backward recursion and DAQP its LDP form; the QP at horizon 30 then took DAQP 17 us to solve and
the step about 1.5 ms to *assemble*: ``N + tail`` matrix products in Python loops for the powers
``Acl^m Bd``, ``N`` for the Lyapunov recursion, ``N`` each for the free response over the horizon
and the tail, and some 60 small numpy calls for the gradient and the bounds. :class:`LdpStep`
forms the same QP -- the same formulas, only their order of summation differs -- with no loop over
the stages:

- **Powers by doubling.** ``Acl^0 .. Acl^(N+tail)`` in ``ceil(log2(N + tail + 1))`` rounds of one
  matrix product (``Acl^(j+a) = Acl^j Acl^a`` for all ``j < a`` at once, the powers stacked);
  ``Acl^m Bd`` and the free response ``Acl^m x_dev`` are then one product each.
- **The Lyapunov sums in closed form.** The recursion ``S_(N-1) = P``, ``S_j = Q + Acl' S_(j+1) Acl``
  of :func:`~spherectl.control.mpc.structured.condensed_hessian` has the solution
  ``S_(N-1-m) = sum_(p<m) (Acl^p)' Q Acl^p + (Acl^m)' P Acl^m``, so ``Y_j = S_j Bd`` is a cumulative sum
  of the ``N`` products ``(Acl^p)' Q P_p`` plus ``(Acl^m)' P P_m`` (``P_p = Acl^p Bd``).
- **The offsets of the speed reference** (``c[k]`` on ``speed_error_integral`` alone, as the linear
  MPC forms them) as one lower-triangular Toeplitz product with the column ``Acl^m e_i``.
- **Block Toeplitz rows as views.** ``G`` (block ``(k, j)`` = ``Acl^(k-1-j) Bd``), ``Mu`` and the
  softened states' rows are sliding windows of the powers read backwards (numpy views of a scratch
  buffer, made once): a model's rows are copied out as contiguous runs, with no index arrays.
- **Templates and scratch buffers** for the constraint matrix ``M`` (its slack columns are
  constants), the bounds (the slacks' and the one-sided rows' infinite sides) and the large arrays
  of a model used for one step; the rate rows are the input rows' differences, each softened
  state's rows solved once for both its sides.
- **No ``Lp``**: the terminal cost enters the Hessian as ``P`` and the gradient as ``P x[N]``
  (``Lp' Lp = P``), so the step needs no eigen-decomposition of ``P``.

The cost left is LAPACK's Cholesky factor of the ``2N x 2N`` Hessian, one BLAS triangular solve on
the distinct constraint rows and DAQP. ``tests/test_mpc_ldp_step.py`` holds every piece to the dense
route (``2 R' R``, ``A``, ``2 R' b`` of :class:`~spherectl.control.mpc.condensed.CondensedQp` with
``structured=False``); ``tests/test_mpc_structured.py`` the closed-loop torques to that route.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.linalg.blas import dtrsm as _dtrsm
from scipy.linalg.lapack import dpotrf as _dpotrf

from ..lqr import STATE_INDEX
from .prediction import sqrt_psd
from .structured import hessian_from_y, solve_lower

__all__ = ["DAQP_INFINITY", "LdpStep", "StepValues", "matrix_powers", "hessian_from_lyapunov"]

DAQP_INFINITY = 1e30
"""What DAQP reads as an infinite bound; a bound beyond it is clipped to it."""

_INTEGRAL = STATE_INDEX["speed_error_integral"]


def matrix_powers(a: np.ndarray, count: int, out: np.ndarray | None = None) -> np.ndarray:
    """``a^0 .. a^(count-1)`` as ``(count, n, n)`` by doubling: each round multiplies the powers it has
    by the next one, ``a^(j+f) = a^j a^f`` for ``j < f``, so ``ceil(log2 count)`` matrix products."""
    n = a.shape[0]
    out = np.empty((count, n, n)) if out is None else out
    out[0] = _identity(n)
    if count > 1:
        out[1] = a
    stacked = out.reshape(count * n, n)  # the powers one under another: a round is one matrix product
    filled = 2
    while filled < count:
        step = min(filled, count - filled)
        np.matmul(stacked[:step * n], out[filled - 1] @ a, out=stacked[filled * n:(filled + step) * n])
        filled += step
    return out


@functools.lru_cache(maxsize=8)
def _identity(n: int) -> np.ndarray:
    """The ``n x n`` identity, read-only (made once a size)."""
    eye = np.eye(n)
    eye.flags.writeable = False
    return eye


def hessian_from_lyapunov(apow: np.ndarray, powers: np.ndarray, q: np.ndarray, p: np.ndarray, n: int) -> np.ndarray:
    """``Y_j = S_j Bd`` (``(N, nx, nu)``) of :func:`~spherectl.control.mpc.structured.condensed_hessian`
    from the closed form of its backward recursion (module docstring): *apow* the powers of ``Acl``
    (``>= N``), *powers* ``[0, Bd, Acl Bd, ...]`` (``>= N + 1``), *q* the stage weight on the state, *p*
    the terminal cost."""
    nx, nu = powers.shape[1], powers.shape[2]
    pb = powers[1:n + 1].transpose(1, 0, 2).reshape(nx, n * nu)  # [P_0 .. P_(N-1)] side by side
    both = (np.concatenate([p, q]) @ pb).reshape(2, nx, n, nu).transpose(0, 2, 1, 3)  # P P_m, Q P_m
    r = np.matmul(apow[:n].transpose(0, 2, 1), both)  # (Acl^m)' P P_m and (Acl^m)' Q P_m
    y = r[0]
    if n > 1:
        y[1:] += np.cumsum(r[1, :n - 1], axis=0)  # sum_(p<m) (Acl^p)' Q P_p
    return y[::-1]


class LdpStep:
    """The LDP form of one :class:`~spherectl.control.mpc.condensed.CondensedQp`'s QP for a single
    prediction model (module docstring): :meth:`model` forms what depends on the model alone,
    :meth:`vectors` what each step adds (the free response, the gradient and the bounds).

    Parameters
    ----------
    qp : CondensedQp
        The condensed QP (its horizon, tail, softened limits, rate rows, slack weights, the MPC's
        stage weights).
    """

    def __init__(self, qp):
        self.qp = qp
        n, nx, nu, t, ns = qp.n, qp.nx, qp.nu, qp.tail, qp.ns
        self.n, self.nx, self.nu, self.tail, self.ns = n, nx, nu, t, ns
        self.stages = n + t
        self.nv = nv = nu * n
        self.h = qp.h
        wx, wu = qp.mpc._wx, qp.mpc._wu
        self.qrest, self.ru = wx.T @ wx, wu.T @ wu
        self.soft_idx = np.array([idx for _, idx, *_ in qp.soft], dtype=int)
        self.nsoft = ns_h = len(qp.soft)
        self.rate_rows = np.array(qp.rate_rows, dtype=int)
        self.rate = np.asarray(qp.rate, dtype=float)[self.rate_rows]
        self.all_rates = list(self.rate_rows) == list(range(nu))
        self.neg_rate = -self.rate
        nr, stages = len(self.rate_rows), self.stages
        # Toeplitz of the speed-reference offsets: [k, m] -> c[k-1-m] (index into [0, c...]), 0 for m >= k
        k_, m_ = np.indices((stages + 1, stages))
        self.offset_index = np.where(m_ < k_, k_ - m_, 0)
        # Block Toeplitz matrices as views. Row (k, r) of G, over the blocks j, is P_(k-1-j)[r, :] for
        # j < k, zero after: a run of consecutive blocks of a sequence read backwards. So a scratch
        # buffer holds, for every state r, the rows P_m[r, :] for m = N+tail-1 .. 0 and then N zero
        # blocks; a row of G is then N consecutive entries of it, and the rows of all stages are the
        # sliding windows of N blocks (numpy views, made once here): a step writes the powers into the
        # buffer and copies the views out, rows of N nu contiguous numbers each. Mu's -K P rows alike.
        self._rev = np.zeros((nx, stages + n, nu))  # [P_(stages-1) .. P_0, 0 .. 0] per state
        self._krev = np.zeros((nu, 2 * n - 1, nu))  # [-K P_(N-2) .. -K P_0, 0, .., 0] (stage k: -K P_(k-1-j))
        self._make_views()
        self.distinct_rows = nv + ns_h * stages
        # M's slack columns (+-1/sqrt(h_slack) on each softened state's upper and lower rows), the rows'
        # order ldp_matrix's: the inputs, the rates, each softened state's upper then lower rows
        sq = qp.sqrt_h_slack
        self.rows = nv + nr * n + 2 * ns_h * stages
        slack = np.zeros((self.rows, ns))
        row = nv + nr * n
        for b in range(ns_h):
            for sign in (-1.0, 1.0):  # x - s <= hi, then x + s >= lo
                slack[row:row + n, b] = sign / sq[b]
                if t:
                    slack[row + n:row + stages, ns_h + b] = sign / sq[ns_h + b]
                row += stages
        self.slack_columns = slack
        self._scratch: dict | None = None
        big = DAQP_INFINITY
        lo, hi = np.zeros(ns + self.rows), np.zeros(ns + self.rows)
        hi[:ns] = big  # s >= 0, scaled by sqrt(h_slack): still 0 and infinite
        base = ns + nv + nr * n
        lo[base:].reshape(ns_h, 2, stages)[:, 0, :] = -big  # upper rows: no lower bound
        hi[base:].reshape(ns_h, 2, stages)[:, 1, :] = big  # lower rows: no upper bound
        self.lo_template, self.hi_template, self.soft_base = lo, hi, base
        self.f_slack = qp.g_slack / sq
        self.identity = np.eye(ns + nv)

    def _make_views(self) -> None:
        """The sliding-window views of :attr:`_rev` and :attr:`_krev` (``__init__``'s comment)."""
        n, nx, nu, stages, nv = self.n, self.nx, self.nu, self.stages, self.nv
        windows = np.lib.stride_tricks.sliding_window_view(self._rev.reshape(nx, -1), nv, axis=1)[:, ::nu]
        # window s starts at P_(stages-1-s): stage k (1..stages) of a row is window stages - k
        self._g_view = windows[:, stages - n:stages][:, ::-1].transpose(1, 0, 2)  # (N, nx, nv): stages 1..N
        self._soft_views = [windows[idx, :stages][::-1] for idx in self.soft_idx]  # (stages, nv): stages 1..stages
        kwin = np.lib.stride_tricks.sliding_window_view(self._krev.reshape(nu, -1), nv, axis=1)[:, ::nu]
        self._mu_view = kwin[:, :n][:, ::-1].transpose(1, 0, 2)  # (N, nu, nv): stage k is window n - 1 - k

    def __getstate__(self) -> dict:
        # a pickled (or deep-copied) view is a copy of its numbers, no longer a view of the buffer the
        # step writes: the views are made again on unpickling, the scratch set on first use
        state = dict(self.__dict__)
        for name in ("_g_view", "_soft_views", "_mu_view"):
            state.pop(name)
        state["_scratch"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._make_views()

    # ------------------------------------------------------------------ the model's part
    def model(self, acl: np.ndarray, bd: np.ndarray, k: np.ndarray, p: np.ndarray, w: float,
              kept: bool = True) -> dict:
        """What the step needs of the prediction model ``(Acl, Bd, K, P, w)``: the powers of ``Acl``, ``G``
        over the horizon, the Hessian's Cholesky factor ``L_V`` and ``M = A L^-T``. With *kept* False
        the arrays are this object's scratch buffers, valid until the next such call (a model used for
        one step: no allocation of the large arrays, ``M``'s slack columns written once)."""
        n, nx, nu, stages, nv = self.n, self.nx, self.nu, self.stages, self.nv
        buf = self._buffers(kept)
        apow = matrix_powers(acl, stages + 1, out=buf["apow"])
        powers = buf["powers"]  # index 0: the zero block; m + 1: Acl^m Bd
        np.matmul(apow[:stages].reshape(stages * nx, nx), bd, out=powers[1:].reshape(stages * nx, nu))
        ruk = self.ru @ k
        q = self.qrest + k.T @ ruk
        q[self.h, self.h] += w * w
        y = hessian_from_lyapunov(apow, powers, q, p, n)
        hvv = hessian_from_y(powers, y, ruk, self.ru, n)
        chol, info = _dpotrf(hvv, lower=1, clean=1, overwrite_a=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"the condensed Hessian is not positive definite (dpotrf info {info})")
        self._rev[:, :stages] = powers[stages:0:-1].transpose(1, 0, 2)  # P_(stages-1) .. P_0 per state
        if n > 1:
            self._krev[:, :n - 1] = np.matmul(-k, powers[n - 1:0:-1]).transpose(1, 0, 2)  # -K P_(N-2) .. -K P_0
        distinct = buf["distinct"]
        distinct[:nv].reshape(n, nu, nv)[...] = self._mu_view
        distinct[:nv].flat[::nv + 1] += 1.0  # Mu = I - (I (x) K) G
        for b, view in enumerate(self._soft_views):
            distinct[nv + b * stages:nv + (b + 1) * stages] = view
        g = buf["g"]
        g.reshape(n, nx, nv)[...] = self._g_view
        solved = _dtrsm(1.0, chol, distinct.T, side=0, lower=1, overwrite_b=1).T  # the rows times L^-T
        if not np.may_share_memory(solved, distinct):  # pragma: no cover - dtrsm solves an F-ordered b in place
            distinct[...] = solved
        return {"acl": acl, "bd": bd, "k": k, "p": p, "w": float(w), "apow": apow, "g": g, "chol": chol,
                "m": self._constraint_matrix(distinct, buf["m"])}

    def _buffers(self, kept: bool) -> dict:
        """The large arrays of :meth:`model`: new ones (*kept*), or the scratch set, made once."""
        if not kept and self._scratch is not None:
            return self._scratch
        n, nx, nu, stages, nv = self.n, self.nx, self.nu, self.stages, self.nv
        buf = {"apow": np.empty((stages + 1, nx, nx)), "powers": np.empty((stages + 1, nx, nu)),
               "distinct": np.empty((self.distinct_rows, nv)), "g": np.empty((n * nx, nv)),
               "m": np.empty((self.rows, self.ns + nv))}
        buf["powers"][0] = 0.0
        buf["m"][:, :self.ns] = self.slack_columns
        if not kept:
            self._scratch = buf
        return buf

    def _constraint_matrix(self, solved: np.ndarray, m: np.ndarray) -> np.ndarray:
        """``M`` (into *m*, whose slack columns are written) from the distinct rows times ``L^-T``
        (:meth:`model`): each rate row the difference of two input rows, each softened state's rows
        twice."""
        n, nu, nv, ns, stages = self.n, self.nu, self.nv, self.ns, self.stages
        v = m[:, ns:]
        v[:nv] = solved[:nv]
        row = nv
        for j in self.rate_rows:  # u[k] - u[k-1]
            inputs = solved[j:nv:nu]
            v[row:row + n] = inputs
            v[row + 1:row + n] -= inputs[:-1]
            row += n
        for b in range(self.nsoft):
            rows = solved[nv + b * stages:nv + (b + 1) * stages]
            v[row:row + stages] = rows
            v[row + stages:row + 2 * stages] = rows
            row += 2 * stages
        return m

    # ------------------------------------------------------------------ the step's part
    def free_response(self, mod: dict, x_init: np.ndarray, c: np.ndarray) -> np.ndarray:
        """``X0`` over the horizon and the tail, ``(N + tail + 1, nx)``: ``x[k+1] = Acl x[k] + c[k]``
        from *x_init*, the tail continuing with the last stage's offset."""
        apow = mod["apow"]
        x = (apow.reshape(-1, self.nx) @ x_init).reshape(self.stages + 1, self.nx)
        if c.any():
            nonzero = np.flatnonzero(c.any(axis=1))
            if len(nonzero) == 1 and nonzero[0] == _INTEGRAL:  # the linear MPC's speed-reference offsets
                ci = c[_INTEGRAL]
                pad = np.zeros(self.stages + 1)
                pad[1:self.n + 1] = ci
                pad[self.n + 1:] = ci[-1]
                x += pad[self.offset_index] @ apow[:self.stages, :, _INTEGRAL]
            else:  # any other offsets: the recursion itself
                acl, n = mod["acl"], self.n
                for j in range(self.stages):
                    x[j + 1] = acl @ x[j] + c[:, min(j, n - 1)]
        return x

    def vectors(self, mod: dict, x_init, c, xref, uref, heading_target, terminal_offset, u_lo, u_hi, u_prev,
                soft_lo, soft_hi):
        """``(f, lo, hi, X0)`` of the LDP form for this step.

        Parameters
        ----------
        mod : dict
            :meth:`model`.
        x_init, c : ndarray
            The deviation ``x[0]`` (nx,) and the model offsets ``c`` (nx, N).
        xref, uref : ndarray
            Stage targets ``(nx, >= N)``, ``(nu, N)``.
        heading_target : ndarray
            ``w`` times the heading target of stages ``0..N-1`` (N,).
        terminal_offset : ndarray
            ``P r[N]``, the terminal target through the terminal cost (nx,).
        u_lo, u_hi : ndarray
            Input bounds, broadcastable to ``(N, nu)``.
        u_prev : ndarray
            The input applied last, as a deviation (nu,).
        soft_lo, soft_hi : ndarray
            Each softened state's bounds over the horizon, ``(nsoft, N)``, or ``(nsoft, 1)`` for one
            bound over every stage (the tail keeps the last stage's).
        """
        n, nu, ns, h, stages = self.n, self.nu, self.ns, self.h, self.stages
        k, w = mod["k"], mod["w"]
        x = self.free_response(mod, x_init, c)
        u0 = -(x[:n] @ k.T)  # (N, nu)
        dx = x[:n] - xref[:, :n].T
        du = u0 - uref.T
        q = np.empty((n + 1, self.nx))
        np.matmul(dx, self.qrest, out=q[:n])
        dru = du @ self.ru
        q[:n] -= dru @ k
        q[:n, h] += w * (w * x[:n, h] - heading_target)
        np.matmul(mod["p"], x[n], out=q[n])
        q[n] -= terminal_offset
        grad = (q[1:].reshape(-1) @ mod["g"]).reshape(n, nu)  # sum_(k>j) P_(k-1-j)' q[k]
        grad += dru
        grad *= 2.0
        f = np.empty(ns + self.nv)
        f[:ns] = self.f_slack
        f[ns:] = solve_lower(mod["chol"], grad.reshape(self.nv))
        lo, hi = self.lo_template.copy(), self.hi_template.copy()
        np.subtract(u_lo, u0, out=lo[ns:ns + self.nv].reshape(n, nu))
        np.subtract(u_hi, u0, out=hi[ns:ns + self.nv].reshape(n, nu))
        nr = len(self.rate_rows)
        if nr:
            ur = u0 if self.all_rates else u0[:, self.rate_rows]
            off = ur.copy()
            off[1:] -= ur[:-1]
            off[0] -= u_prev[self.rate_rows]
            rows = slice(ns + self.nv, self.soft_base)
            np.subtract(self.neg_rate, off, out=lo[rows].reshape(nr, n).T)
            np.subtract(self.rate, off, out=hi[rows].reshape(nr, n).T)
        if self.nsoft:  # each softened state's upper rows, then its lower rows, over the stages
            off = x[1:, self.soft_idx].T  # (nsoft, stages)
            lo_v = lo[self.soft_base:].reshape(self.nsoft, 2, stages)[:, 1, :]
            hi_v = hi[self.soft_base:].reshape(self.nsoft, 2, stages)[:, 0, :]
            if soft_hi.shape[1] == 1:  # one bound over the horizon, and so over the tail
                np.subtract(soft_hi, off, out=hi_v)
                np.subtract(soft_lo, off, out=lo_v)
            else:
                np.subtract(soft_hi, off[:, :n], out=hi_v[:, :n])
                np.subtract(soft_lo, off[:, :n], out=lo_v[:, :n])
                if self.tail:  # the tail keeps the last stage's bound
                    np.subtract(soft_hi[:, -1:], off[:, n:], out=hi_v[:, n:])
                    np.subtract(soft_lo[:, -1:], off[:, n:], out=lo_v[:, n:])
        np.maximum(lo, -DAQP_INFINITY, out=lo)
        np.minimum(hi, DAQP_INFINITY, out=hi)
        return f, lo, hi, x

    def solution(self, mod: dict, y: np.ndarray) -> np.ndarray:
        """``z = [s, V]`` of a solution *y* of the LDP form (``y = [sqrt(h_slack) s, L_V' V]``)."""
        ns = self.ns
        return np.concatenate([y[:ns] / self.qp.sqrt_h_slack, solve_lower(mod["chol"], y[ns:], transpose=True)])



class StepValues(dict):
    """The parameter values of the sparse problem (:meth:`LinearMpc._parameter_values
    <spherectl.control.mpc.base.LinearMpc._parameter_values>`, by the same names) as the whole-array
    step reads them: the terminal cost ``P`` itself, the last stage's target ``xref_end``, the input
    bounds as one row and each softened limit's bounds as one column (:attr:`u_lo_row` ...). The
    entries only the other routes read -- ``Lp`` (an eigen-decomposition of ``P``), the
    ``terminal_target``, the bounds stage by stage -- are made on first access, so that a route or a
    recorder that asks for them (the dense QP's :meth:`~spherectl.control.mpc.condensed.CondensedQp.data`)
    gets the values :meth:`_parameter_values` would have given.

    Parameters
    ----------
    entries : dict
        ``Acl, Bd, K, P, x_init, xref (nx, N), xref_end, uref, c, heading_weight, heading_target,
        u_prev, model_key``.
    n : int
        Horizon.
    u_lo, u_hi : ndarray
        Input bounds (deviations), one for every stage (nu,).
    soft_names : list of str
        The softened limits' names, in :attr:`CondensedQp.soft <spherectl.control.mpc.condensed.CondensedQp>`'s order.
    soft_lo, soft_hi : ndarray
        Their bounds (deviations), one for every stage (nsoft,).
    """

    def __init__(self, entries: dict, n: int, u_lo, u_hi, soft_names, soft_lo, soft_hi):
        super().__init__(entries)
        self.n, self.soft_names = int(n), list(soft_names)
        self.u_lo_row, self.u_hi_row = u_lo, u_hi
        self.soft_lo_col = np.asarray(soft_lo, dtype=float).reshape(-1, 1)
        self.soft_hi_col = np.asarray(soft_hi, dtype=float).reshape(-1, 1)

    def __missing__(self, key):
        n = self.n
        if key == "Lp":
            value = sqrt_psd(self["P"])
        elif key == "terminal_target":
            value = self["Lp"] @ self["xref_end"]
        elif key in ("u_lo", "u_hi"):
            value = np.repeat(np.asarray(self.u_lo_row if key == "u_lo" else self.u_hi_row)[:, None], n, axis=1)
        elif key.endswith(("_lo", "_hi")) and key[:-3] in self.soft_names:
            b = self.soft_names.index(key[:-3])
            value = np.full(n, (self.soft_lo_col if key.endswith("_lo") else self.soft_hi_col)[b, 0])
        else:
            raise KeyError(key)
        self[key] = value
        return value
