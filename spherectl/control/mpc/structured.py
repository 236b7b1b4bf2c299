"""The condensed QP's Hessian by a backward recursion, and its LDP form for DAQP (issue 19).

Two exact rewritings of the arithmetic of :class:`~spherectl.control.mpc.condensed.CondensedQp`
that take the horizon-60 step from cubic towards linear cost in the horizon; the QP is the same,
only rounding differs (``tests/test_mpc_structured.py`` holds them to today's route).

**The Hessian without ``R^T R``.** For one prediction model, with ``P_m = Acl^m Bd`` (the powers the
block-Toeplitz condensing already has) the prediction is ``x[k] = X0[k] + sum_(j<k) P_(k-1-j) v[j]``
and the input ``u[k] = v[k] - K x[k]``. The condensed cost's quadratic part in ``V`` is then::

    sum_(k=1..N) x[k]' Q_k x[k]  -  2 sum_k v[k]' Ru K x[k]  +  sum_k v[k]' Ru v[k]

with ``Ru = Wu' Wu``, ``Q_k = Wx' Wx + w^2 e_h e_h' + K' Ru K`` for ``k < N`` and ``Q_N = Lp' Lp``
(the terminal cost ``P``). Block ``(i, j)``, ``i <= j``, of the first sum is
``sum_(k>j) P_(k-1-i)' Q_k P_(k-1-j) = P_(j-i)' S_j Bd`` since ``P_(k-1-i) = Acl^(k-1-j) P_(j-i)``, with
``S_j = sum_(p>=0) (Acl^p)' Q_(j+1+p) Acl^p`` from the backward (Lyapunov) recursion
``S_(N-1) = Q_N``, ``S_j = Q_(j+1) + Acl' S_(j+1) Acl``: ``N`` products of ``nx x nx`` matrices and
``N^2`` blocks of ``nu x nu`` instead of ``R' R`` (``(nx + nu + 1) N + nx`` rows by ``nu N``
columns: ``~ 2 (nx + nu) nu^2 N^3`` multiply-adds; 11 M at horizon 60). The cross term's block
``(k, j)``, ``j < k``, is ``-Ru K P_(k-1-j)`` (and its transpose above the diagonal).

**The LDP form.** DAQP solves a QP ``min 1/2 z' H z + f' z`` by first factoring ``H = L L'`` and
forming ``M = A L^-T`` row by row in its own loops (for the horizon-60 QP, 126 variables and 780
rows, 2.6 ms of a 2.9 ms solve, measured). With ``z = L^-T y`` the QP is the least-distance problem
``min 1/2 |y|^2 + (L^-1 f)' y`` subject to ``lo <= M y <= hi``; its constraints take the same
values, so its multipliers (and the warm start) are the same. Here ``L`` is block diagonal (the
slacks' Hessian is diagonal and uncoupled), ``L_V`` is LAPACK's Cholesky factor and ``M`` one
triangular solve (BLAS) on the distinct rows only: the input rows ``Mu``, each softened state's
prediction rows once (its upper and lower rows share them) -- the rate rows are differences of
the input rows, so their ``M`` rows are the same differences. DAQP is then handed ``H = I``.

For one prediction model the controller's step takes :mod:`~spherectl.control.mpc.ldp_step` (the
same formulas in whole arrays, without the loops over the stages); :func:`ldp_model` and
:func:`ldp_gradient` stay as the stage-by-stage form it is checked against and as the route of
issue 19's second session that ``benchmarks/bench_step.py`` runs beside it.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.linalg.lapack import dtrtrs as _dtrtrs

__all__ = ["condensed_hessian", "hessian_from_y", "ldp_rows", "solve_lower", "ldp_model", "ldp_matrix", "ldp_gradient"]


def condensed_hessian(powers: np.ndarray, acl: np.ndarray, k: np.ndarray, wx: np.ndarray, wu: np.ndarray,
                      w: float, h: int, lp: np.ndarray, n: int) -> np.ndarray:
    """``2 R' R`` of the condensed QP in the input corrections ``V`` (``(nu N, nu N)``) for one model
    (module docstring).

    Parameters
    ----------
    powers : ndarray, shape (>= N + 1, nx, nu)
        ``powers[0] = 0``, ``powers[m + 1] = Acl^m Bd``.
    acl, k : ndarray
        ``Acl = Ad - Bd K`` (nx, nx) and the prestabilising gain ``K`` (nu, nx).
    wx, wu : ndarray
        Stage weights' square roots, ``Wx`` (nx, nx) without the heading, ``Wu`` (nu, nu).
    w : float
        Heading weight (its square root times the fade), on state *h*.
    lp : ndarray
        ``Lp`` with ``Lp' Lp = P``, the terminal cost.
    n : int
        Horizon ``N``.
    """
    nx, nu = powers.shape[1], powers.shape[2]
    ru = wu.T @ wu
    ruk = ru @ k
    q = wx.T @ wx + k.T @ ruk
    q[h, h] += w * w
    s = lp.T @ lp
    bd = powers[1]
    y = np.empty((n, nx, nu))  # Y_j = S_j Bd
    y[n - 1] = s @ bd
    at = acl.T
    for j in range(n - 2, -1, -1):
        s = q + at @ s @ acl
        y[j] = s @ bd
    return hessian_from_y(powers, y, ruk, ru, n)


def hessian_from_y(powers: np.ndarray, y: np.ndarray, ruk: np.ndarray, ru: np.ndarray, n: int) -> np.ndarray:
    """``2 R' R`` in ``V`` from ``Y_j = S_j Bd`` (``(N, nx, nu)``, :func:`condensed_hessian`): the x-terms'
    blocks ``P_(j-i)' Y_j`` (``i <= j``), the cross term ``-Ru K P_(i-1-j)`` (*ruk* ``= Ru K``) and ``Ru`` on
    the diagonal."""
    nx, nu = powers.shape[1], powers.shape[2]
    nv = n * nu
    # T[(d, a), (j, b)] = (P_d' Y_j)[a, b]: one matrix product
    t = powers[1:n + 1].transpose(0, 2, 1).reshape(nv, nx) @ y.transpose(1, 0, 2).reshape(nx, nv)
    c = np.matmul(ruk, powers[:n]).reshape(-1)  # c[m] = Ru K P_(m-1), c[0] = 0
    source = np.concatenate([t.reshape(-1), -c, ru.reshape(-1)])
    first, second = _hessian_indices(n, nu)
    hmat = np.take(source, first)
    hmat += np.take(source, second)
    hmat *= 2.0
    return hmat


@functools.lru_cache(maxsize=16)
def _hessian_indices(n: int, nu: int):
    """Two ``(nu n, nu n)`` index arrays into ``[T, -c, Ru]`` (:func:`hessian_from_y`) whose entries add
    up to block ``(i, j)`` of the Hessian over ``(i, a), (j, b)``: the first ``T[(j - i, a), (j, b)]`` for
    ``i <= j`` (the x-terms) and ``-c[i - j, a, b]`` for ``i > j`` (the cross term); the second the
    transposed pair, ``T[(i - j, b), (i, a)]`` for ``i > j`` and ``-c[j - i, b, a]`` for ``i < j``, and
    ``Ru[a, b]`` on the diagonal blocks."""
    i, a, j, b = np.indices((n, nu, n, nu)).reshape(4, n * nu, n * nu)
    nv = n * nu
    size_t, size_c = nv * nv, n * nu * nu
    d = j - i
    into_t = lambda dd, aa, jj, bb: (dd * nu + aa) * nv + jj * nu + bb  # noqa: E731
    into_c = lambda dd, aa, bb: size_t + (dd * nu + aa) * nu + bb  # noqa: E731
    first = np.where(d >= 0, into_t(np.maximum(d, 0), a, j, b), into_c(np.maximum(-d, 0), a, b))
    second = np.where(d < 0, into_t(np.maximum(-d, 0), b, i, a),
                      np.where(d > 0, into_c(np.maximum(d, 0), b, a), size_t + size_c + a * nu + b))
    return first, second


def ldp_rows(hvv: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(L, rows L^-T)``: the lower Cholesky factor of *hvv* (``hvv = L L'``) and the rows of a
    constraint matrix in ``V`` carried over to ``y = L' V`` (module docstring)."""
    chol = np.linalg.cholesky(hvv)
    return chol, solve_lower(chol, rows.T).T


def solve_lower(chol: np.ndarray, b: np.ndarray, transpose: bool = False) -> np.ndarray:
    """``L^-1 b`` (``L^-T b`` with *transpose*) for a lower-triangular *chol* (LAPACK's ``dtrtrs``
    called directly: scipy's ``solve_triangular`` checks its arguments for ~30 us a call)."""
    x, info = _dtrtrs(chol, b, lower=1, trans=1 if transpose else 0)
    if info != 0:  # pragma: no cover - a Cholesky factor has a nonzero diagonal
        raise np.linalg.LinAlgError(f"dtrtrs info {info}")
    return x


def ldp_model(qp, values) -> dict:
    """For one prediction model (2-D ``Acl``): what a :class:`~spherectl.control.mpc.condensed.CondensedQp`
    step needs of the model in the LDP form -- the powers ``Acl^m Bd``, the Cholesky factor ``L_V``
    of the Hessian (:func:`condensed_hessian`) and ``M`` (:func:`ldp_matrix`) -- without forming
    ``G``, ``R`` or the dense constraint matrix."""
    n, nx, nu, t = qp.n, qp.nx, qp.nu, qp.tail
    acl, bd, k, lp = values["Acl"], values["Bd"], values["K"], values["Lp"]
    w = float(values["heading_weight"])
    powers = np.empty((n + t + 1, nx, nu))  # index 0: the zero block; m + 1: Acl^m Bd
    powers[0] = 0.0
    powers[1] = bd
    for m in range(2, n + t + 1):
        powers[m] = acl @ powers[m - 1]
    index = _toeplitz_index(n, t)
    nv = n * nu
    mu = np.eye(nv) - np.matmul(k, powers)[index[:n]].transpose(0, 2, 1, 3).reshape(nv, nv)
    soft = [powers[:, idx, :][index[1:]].reshape(n + t, nv) for _, idx, *_ in qp.soft]  # stages 1..N+tail
    hvv = condensed_hessian(powers, acl, k, qp.mpc._wx, qp.mpc._wu, w, qp.h, lp, n)
    chol, solved = ldp_rows(hvv, np.vstack([mu, *soft]) if soft else mu)
    return {"acl": acl, "bd": bd, "k": k, "lp": lp, "w": w, "powers": powers, "chol": chol,
            "m": ldp_matrix(qp, solved)}


def ldp_matrix(qp, solved: np.ndarray) -> np.ndarray:
    """``M = A L^-T`` in the row order of the dense constraint matrix (input rows, rate rows, each
    softened state's upper then lower rows over the horizon and the tail) from *solved*, the
    distinct rows' ``L_V^-1`` images (the input rows ``Mu``, then each softened state's prediction
    rows), and the slack columns (``+-1`` over ``sqrt(h_slack)``)."""
    n, nu, ns, t = qp.n, qp.nu, qp.ns, qp.tail
    nv, ns_h, stages = n * nu, len(qp.soft), n + qp.tail
    m = np.zeros((nv + len(qp.rate_rows) * n + 2 * ns_h * stages, ns + nv))
    m[:nv, ns:] = solved[:nv]
    row = nv
    m3 = solved[:nv].reshape(n, nu, nv)
    for j in qp.rate_rows:  # u[k] - u[k-1]: the difference of two input rows
        d = m[row:row + n, ns:]
        d[:] = m3[:, j, :]
        d[1:] -= m3[:-1, j, :]
        row += n
    for b in range(ns_h):
        src = solved[nv + b * stages:nv + (b + 1) * stages]
        for sign in (-1.0, 1.0):  # x - s <= hi, then x + s >= lo
            m[row:row + stages, ns:] = src
            m[row:row + n, b] = sign / qp.sqrt_h_slack[b]
            if t:
                m[row + n:row + stages, ns_h + b] = sign / qp.sqrt_h_slack[ns_h + b]
            row += stages
    return m


def ldp_gradient(qp, mats: dict, x0: np.ndarray, u0: np.ndarray, values) -> np.ndarray:
    """The condensed QP's gradient in ``V`` (``2 R' b``, ``(nu N,)``) for one model without ``R``:
    with the residual offsets ``b`` of the free response ``X0`` and inputs ``U0``, the state parts
    ``q[k] = Wx' bx[k] + w e_h bh[k] - K' Wu' bu[k]`` (``k < N``), ``q[N] = Lp' bt`` enter block ``j`` as
    ``sum_(k>j) P_(k-1-j)' q[k]`` (one matrix product, gathered along the diagonals), the input part
    as ``Wu' bu[j]``."""
    n, nu, h = qp.n, qp.nu, qp.h
    wx, wu = qp.mpc._wx, qp.mpc._wu
    k, lp, w, powers = mats["k"], mats["lp"], mats["w"], mats["powers"]
    bx = (x0[:n] - values["xref"].T) @ wx.T
    bu = (u0.reshape(n, nu) - values["uref"].T) @ wu.T
    bh = w * x0[:n, h] - values["heading_target"]
    q = np.empty((n + 1, x0.shape[1]))
    q[:n] = bx @ wx - (bu @ wu) @ k
    q[:n, h] += w * bh
    q[n] = (lp @ x0[n] - values["terminal_target"]) @ lp
    wm = (powers[1:n + 1].transpose(0, 2, 1).reshape(n * nu, -1) @ q.T).reshape(n, nu, n + 1)  # P_m' q[k]
    m_, k_, mask = _gradient_index(n)
    gx = np.einsum("jma,jm->ja", wm[m_, :, k_], mask)
    return 2.0 * (gx + bu @ wu).reshape(n * nu)


@functools.lru_cache(maxsize=16)
def _toeplitz_index(n: int, t: int) -> np.ndarray:
    """``index[k, j]``: which power ``Acl^(k-1-j) Bd`` (as ``powers`` numbers them; 0 the zero block)
    is block ``j`` of stage ``k``, ``k = 0..N+t``."""
    stage = np.arange(n + t + 1)[:, None]
    block = np.arange(n)[None, :]
    return np.where(block < stage, stage - block, 0)


@functools.lru_cache(maxsize=16)
def _gradient_index(n: int):
    """``(m, k, mask)`` over ``(j, m)``: the power ``m``, the stage ``k = j + 1 + m`` (clipped) and
    whether ``k <= N``, for :func:`ldp_gradient`."""
    j, m = np.indices((n, n))
    k = j + 1 + m
    return m, np.minimum(k, n), (k <= n).astype(float)
