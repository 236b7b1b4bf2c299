"""Loop margins of a gain schedule's discrete loops, each frequency response evaluated once, in one batch.

:func:`loop_margins` gives, per grid speed and input loop, the numbers of python-control's route
(``StateSpace.__call__`` on the unit circle, ``stability_margins`` of the response as an
interpolating FRD, ``disk_margins``) **bit for bit**, computed the same way but without its
per-point Python: the resolvent ``C (zI - A)^-1 B + D`` of all frequencies in one stacked
``numpy.linalg.solve`` (python-control, without slycot, solves the same matrices one frequency at a
time with the same LAPACK routine), the FRD's cubic smoothing spline (``splprep``, ``s = 0``)
evaluated at all grid points in one ``splev`` call (FITPACK evaluates each point alone), the
crossings refined by the same ``brentq`` and ``minimize_scalar`` calls on the same functions, and
the disk margin's per-frequency formulas in whole arrays (the two transcendental steps, ``log10``
and ``arccos``, evaluated as python-control evaluates them, one frequency at a time, at the
frequencies that can hold the minimum). Where a batch cannot stand in for the per-point route (a
singular resolvent at a pole, NaN in the disk margin) python-control's own functions are called.
``tests/test_margins.py`` compares every number with python-control's.
"""

from __future__ import annotations

import math

import numpy as np

from ..exceptions import ParameterError
from .lqr import DESIGN_INPUTS

__all__ = ["MARGIN_ROUTES", "loop_margins", "resolvent_response", "frd_margins", "siso_disk_margins"]


def resolvent_response(a, b, c, d, z) -> np.ndarray:
    """``C (z I - A)^-1 B + D`` of a SISO state space at every point of *z* (1-D complex): python-control's
    ``StateSpace.horner`` without slycot, all points in one stacked solve (the same values bit for bit).

    Raises
    ------
    numpy.linalg.LinAlgError
        A point of *z* is a pole (python-control then warns and returns inf or NaN there).
    """
    a, b, c, d = (np.asarray(m, dtype=float) for m in (a, b, c, d))
    z = np.atleast_1d(z).astype(complex, copy=False)
    n = a.shape[0]
    xr = np.linalg.solve(z[:, None, None] * np.eye(n) - a, b)
    return (c @ xr + d)[:, 0, 0]


def _spline(response, omega):
    """The interpolating FRD of python-control (``FRD(..., smooth=True)``): its spline and its evaluation
    ``G(1j w)`` at a frequency (a float: a complex scalar) or an array of them (one ``splev`` call)."""
    from scipy.interpolate import splev, splprep  # heavy (scipy.interpolate): only for the margins

    degree = 3 if omega.size > 3 else omega.size - 1
    tck, _ = splprep(u=omega, x=[np.real(response), np.imag(response)], w=1.0 / (np.absolute(response) + 0.001),
                     s=0.0, k=degree)

    def at(w):
        scalar, w = np.ndim(w) == 0, np.array(w, dtype=float, ndmin=1)
        if w.size == 0:
            return np.empty(0, dtype=complex)
        re, im = splev(w, tck, der=0)
        out = np.empty(re.shape, dtype=complex)
        out[:] = re + 1.0j * im
        return out[0] if scalar else out

    return at


def frd_margins(response, omega) -> tuple:
    """``control.stability_margins(control.frd(response, omega))`` of a SISO loop: gain margin, phase margin
    [deg], stability margin, phase and gain crossover and stability-margin frequencies [rad/s], the same
    numbers by the same steps (python-control's FRD branch), the spline evaluated in whole arrays."""
    from scipy import optimize  # heavy (scipy.optimize): only for the margins

    omega = np.array(omega, dtype=float, ndmin=1)
    response = np.array(response, dtype=complex, ndmin=1)
    g = _spline(response, omega)

    def _mod(w):
        return np.abs(g(w)) - 1

    def _arg(w):
        return np.angle(-g(w))

    def _dstab(w):
        return np.abs(g(w) + 1.)

    widx = np.where(np.diff(np.sign(_arg(omega))))[0]
    widx = widx[np.real(g(omega[widx])) <= 0]
    w_180 = np.array([optimize.brentq(_arg, omega[i], omega[i + 1]) for i in widx])
    w180_resp = g(w_180)
    widx = np.where(np.diff(np.sign(_mod(omega))))[0]
    wc = np.array([optimize.brentq(_mod, omega[i], omega[i + 1]) for i in widx])
    wc_resp = g(wc)
    widx, = np.where(np.diff(np.sign(np.diff(_dstab(omega)))) > 0)
    wstab = np.array([optimize.minimize_scalar(_dstab, bracket=(omega[i], omega[i + 1])).x for i in widx])
    wstab = wstab[(wstab >= omega[0]) * (wstab <= omega[-1])]
    ws_resp = g(wstab)
    with np.errstate(all="ignore"):
        gm = 1. / np.abs(w180_resp)
    pm = np.remainder(np.angle(wc_resp, deg=True), 360.) - 180.
    sm = np.abs(ws_resp + 1.)
    if gm.shape[0] and not np.isinf(gm).all():
        with np.errstate(all="ignore"):
            gmidx = np.where(np.abs(np.log(gm)) == np.min(np.abs(np.log(gm))))
    else:
        gmidx = -1
    if pm.shape[0]:
        pmidx = np.where(np.abs(pm) == np.amin(np.abs(pm)))[0]
    return ((not gmidx != -1 and float("inf")) or gm[gmidx][0],
            (not pm.shape[0] and float("inf")) or pm[pmidx][0],
            (not sm.shape[0] and float("inf")) or np.amin(sm),
            (not gmidx != -1 and float("nan")) or w_180[gmidx][0],
            (not wc.shape[0] and float("nan")) or wc[pmidx][0],
            (not wstab.shape[0] and float("nan")) or wstab[sm == np.amin(sm)][0])


def siso_disk_margins(st_magnitude, skew: float = 0.0):
    """The worst-case disk margin, its gain margin [dB] and phase margin [deg] from the magnitude of the
    balanced sensitivity ``S + (skew - 1)/2`` per frequency, as ``control.disk_margins`` computes them for a
    SISO loop without slycot; None where that route would meet NaN (the caller then calls it).

    The arithmetic is python-control's in whole arrays; ``log10`` and ``arccos`` (whose vector and scalar
    evaluations may round differently) are evaluated per frequency as there, at every frequency whose array
    value lies within a few units in the last place of the least."""
    dm = 1.0 / np.asarray(st_magnitude, dtype=float)
    if dm.shape[0] == 0 or np.isnan(dm).any():
        return None

    def gain_db(x):
        gamma_min = (1 - 0.5 * x * (1 - skew)) / (1 + 0.5 * x * (1 + skew))
        gamma_max = (1 + 0.5 * x * (1 - skew)) / (1 - 0.5 * x * (1 + skew))
        return 20. * np.log10(np.minimum(1 / gamma_min, gamma_max)), gamma_min, gamma_max

    def phase_deg(gamma_min, gamma_max):
        cos_pm = (1 + gamma_min * gamma_max) / (gamma_min + gamma_max)
        return np.where(np.isinf(gamma_max), 90.0, np.where(np.abs(cos_pm) >= 1.0, np.inf,
                                                              np.rad2deg(np.arccos(np.clip(cos_pm, -1, 1)))))

    with np.errstate(divide="ignore", invalid="ignore"):
        dgm, gmin, gmax = gain_db(dm)
        dgm = np.where(np.isnan(dgm), np.inf, dgm)
        dpm = phase_deg(gmin, gmax)
    if np.isnan(dpm).any():
        return None

    def least(values, scalar):
        """The least of per-frequency values as the scalar route computes them (inf when all are)."""
        low = np.min(values)
        if not np.isfinite(low):
            return low
        near = np.flatnonzero(values <= low + 8 * np.spacing(abs(low)) + 1e-300)
        return min(scalar(dm[i]) for i in near)

    def scalar_gain(x):
        with np.errstate(divide="ignore", invalid="ignore"):
            v = 20. * np.log10(np.minimum(1 / ((1 - 0.5 * x * (1 - skew)) / (1 + 0.5 * x * (1 + skew))),
                                          (1 + 0.5 * x * (1 - skew)) / (1 - 0.5 * x * (1 + skew))))
        return float("inf") if np.isnan(v) else v

    def scalar_phase(x):
        with np.errstate(divide="ignore", invalid="ignore"):
            gamma_min = (1 - 0.5 * x * (1 - skew)) / (1 + 0.5 * x * (1 + skew))
            gamma_max = (1 + 0.5 * x * (1 - skew)) / (1 - 0.5 * x * (1 + skew))
            if np.isinf(gamma_max):
                return 90.0
            c = (1 + gamma_min * gamma_max) / (gamma_min + gamma_max)
            return float("Inf") if abs(c) >= 1.0 else np.rad2deg(np.arccos(c))

    return np.amin(dm), least(dgm, scalar_gain), least(dpm, scalar_phase)


def _loop_entry(control, loop, omega, z) -> dict:
    """The margins of one SISO discrete loop (a python-control StateSpace) on the frequency grid *omega*
    (``z = exp(1j omega ts)``)."""
    try:
        response = resolvent_response(loop.A, loop.B, loop.C, loop.D, z)
    except np.linalg.LinAlgError:  # a pole on the grid: python-control's own handling
        response = np.asarray(loop(z)).ravel()
    gm, pm, _, wpc, wgc, _ = frd_margins(response, omega)
    disk = None
    identity = control.ss([], [], [], np.eye(1))
    st = identity.feedback(loop) + 0.5 * (0.0 - 1) * identity  # disk_margins' balanced sensitivity, skew 0
    try:
        disk = siso_disk_margins(np.abs(resolvent_response(st.A, st.B, st.C, st.D, z)))
    except np.linalg.LinAlgError:
        pass
    return _entry(response, (gm, pm, wpc, wgc), disk if disk is not None else control.disk_margins(loop, omega))


def _python_control_entry(control, loop, omega, z) -> dict:
    """:func:`_loop_entry` by python-control's own route: ``StateSpace.__call__`` of the whole grid,
    ``stability_margins`` of a ``control.frd``, ``disk_margins`` (the route the batched one replaced)."""
    response = np.asarray(loop(z)).ravel()
    gm, pm, _, wpc, wgc, _ = control.stability_margins(control.frd(response, omega))
    return _entry(response, (gm, pm, wpc, wgc), control.disk_margins(loop, omega))


def _entry(response, classical, disk) -> dict:
    """One loop's entry of :func:`loop_margins` from its frequency response, ``(gm, pm, wpc, wgc)`` and
    ``(dm, dgm, dpm)`` (infinite or NaN margins as None)."""
    gm, pm, wpc, wgc = classical
    dm, dgm, dpm = disk
    return {"gain_margin": _finite(gm), "gain_margin_db": _finite(20 * math.log10(gm)) if gm > 0 else None,
            "phase_margin_deg": _finite(pm), "phase_crossover_rad_s": _finite(wpc),
            "gain_crossover_rad_s": _finite(wgc), "min_distance_to_minus_one": float(np.min(np.abs(1.0 + response))),
            "disk_margin": _finite(dm), "disk_gain_margin_db": _finite(dgm), "disk_phase_margin_deg": _finite(dpm)}


MARGIN_ROUTES = ("batched", "python-control")
"""The routes of :func:`loop_margins`: the batched one (default) and python-control's own, which it equals."""


def loop_margins(schedule, *, omega=None, route: str = "batched") -> list[dict]:
    """Margins per grid speed of a :class:`~spherectl.control.schedule.GainSchedule`, of the discrete loops
    at the sample time, each input loop broken at the plant input with the other loop closed.

    Per input: python-control's ``stability_margins`` evaluated on the frequency response over
    *omega* (default: 1000 log-spaced frequencies from 1e-3 rad/s to just below the Nyquist
    frequency; ``method="frd"`` of a ``control.frd``): gain margin (a factor; below 1 it is the
    *downward* margin of a loop around an open-loop unstable plant) and in dB, phase margin
    [deg], crossover frequencies [rad/s]; the least distance ``min |1 + L|`` over the same grid;
    and the balanced disk margin of the loop (``control.disk_margins``, skew 0). The polynomial
    method of ``stability_margins`` is not used: on these loops (integrators on the unit circle,
    order 10) it gave results that disagree with the frequency response. The numbers are
    python-control's bit for bit (see the module docstring for how they are computed at once);
    ``route="python-control"`` computes them with python-control's functions themselves (about 14 times
    slower: the reference the tests and ``benchmarks/bench_report_figures.py`` compare with).
    """
    if route not in MARGIN_ROUTES:
        raise ParameterError(f"route = {route!r} is not allowed: one of {', '.join(MARGIN_ROUTES)}")
    entry_of = _loop_entry if route == "batched" else _python_control_entry
    import control  # heavy (0.7 s with scipy.signal): only for the loop margins

    ts = schedule.config.sample_time
    if omega is None:
        omega = np.logspace(-3, math.log10(0.999 * math.pi / ts), 1000)
    omega = np.asarray(omega, dtype=float)
    z = np.exp(1j * omega * ts)
    out = []
    for d in schedule.designs:
        keep = d.active
        ad, bd, k = d.Ad[np.ix_(keep, keep)], d.Bd[keep], d.K_discrete[:, keep]
        entry = {"speed": d.speed}
        for i, name in enumerate(DESIGN_INPUTS):
            j = 1 - i
            loop = control.ss(ad - bd[:, [j]] @ k[[j], :], bd[:, [i]], k[[i], :], 0.0, ts)
            entry[name] = entry_of(control, loop, omega, z)
        out.append(entry)
    return out


def _finite(value):
    v = float(value)
    return v if math.isfinite(v) else None
