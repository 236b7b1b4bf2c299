"""The batched loop margins (spherectl.control.margins) against python-control's own route, number for number,
and against closed forms."""

from __future__ import annotations

import dataclasses
import math

import control
import numpy as np
import pytest

import spherectl as sc
from spherectl.control.lqr import DESIGN_INPUTS
from spherectl.control.margins import frd_margins, loop_margins, resolvent_response, siso_disk_margins


@pytest.fixture(scope="module")
def schedule():
    config = sc.load_lqr_config("controllers/lqr_cruise.toml")
    return sc.design_schedule(sc.preset(), dataclasses.replace(config, speeds=(0.0, 1.0, config.top_speed)))


def test_loop_margins_equal_python_control_bit_for_bit(schedule):
    ts = schedule.config.sample_time
    for omega in (np.logspace(-3, math.log10(0.999 * math.pi / ts), 1000), np.logspace(-2, 2.5, 157)):
        ours = loop_margins(schedule, omega=omega)
        theirs = loop_margins(schedule, omega=omega, route="python-control")  # python-control's own functions
        assert ours == theirs  # floats compared with ==: the same bits
    default = loop_margins(schedule)
    assert default == ours_default(schedule)
    # the loops have margins worth comparing: crossovers found, finite disk margins
    assert all(m["drive_torque"]["gain_crossover_rad_s"] is not None for m in default)
    assert all(m[n]["disk_margin"] is not None and m[n]["disk_margin"] > 0.5 for m in default for n in DESIGN_INPUTS)


def ours_default(schedule):
    ts = schedule.config.sample_time
    return loop_margins(schedule, omega=np.logspace(-3, math.log10(0.999 * math.pi / ts), 1000), route="python-control")


def test_loop_margins_route_is_checked(schedule):
    with pytest.raises(sc.ParameterError, match=r"route = 'slycot' is not allowed: one of batched, python-control"):
        loop_margins(schedule, route="slycot")


def test_resolvent_response_closed_form_and_pole():
    # diagonal A: C (zI - A)^-1 B + D = d + sum c_i b_i / (z - a_i)
    a = np.diag([0.5, -0.3, 0.9])
    b = np.array([[1.0], [2.0], [-1.0]])
    c = np.array([[0.7, -0.2, 1.5]])
    z = np.exp(1j * np.linspace(0.01, 3.1, 50))
    expected = 0.25 + sum(c[0, i] * b[i, 0] / (z - a[i, i]) for i in range(3))
    got = resolvent_response(a, b, c, [[0.25]], z)
    assert np.allclose(got, expected, rtol=1e-13, atol=0)
    loop = control.ss(a, b, c, [[0.25]], 0.01)
    assert np.array_equal(got, np.asarray(loop(z)).ravel())  # python-control's values, bit for bit
    with pytest.raises(np.linalg.LinAlgError):
        resolvent_response(a, b, c, [[0.25]], np.array([1j, 0.5 + 0j]))  # z = 0.5 is a pole


def test_frd_margins_equal_stability_margins_on_a_loop_with_both_crossovers():
    # a discrete loop with an integrator, a lag and a delay: gain crossover and phase crossover
    ts = 0.01
    num = np.convolve([0.0, 0.05], [1.0, 0.3])
    den = np.convolve(np.convolve([1.0, -1.0], [1.0, -0.8]), [1.0, 0.0])
    loop = control.tf(num, den, ts)
    omega = np.logspace(-1, math.log10(0.999 * math.pi / ts), 400)
    response = np.asarray(loop(np.exp(1j * omega * ts))).ravel()
    ours = frd_margins(response, omega)
    theirs = control.stability_margins(control.frd(response, omega))
    assert [float(v) for v in ours] == [float(v) for v in theirs]
    gm, pm, _, wpc, wgc, _ = ours
    assert math.isfinite(gm) and gm > 1 and 0 < pm < 90 and wgc < wpc
    # at the gain crossover |L| = 1, at the phase crossover the phase is -180 deg (spline of the data)
    assert abs(abs(loop(np.exp(1j * wgc * ts))) - 1) < 1e-3
    assert abs(np.angle(-loop(np.exp(1j * wpc * ts)))) < 1e-3


def test_disk_margins_closed_form_of_a_static_gain():
    # L = k (no dynamics): S = 1/(1+k), |S - 1/2| = |1-k| / (2 (1+k)), so the disk margin is 2 (1+k) / |1-k|;
    # the disk's gain margin 20 log10((1 + dm/2) / (1 - dm/2)) when dm < 2
    for k in (0.2, 0.5, 3.0, 9.0):
        st = abs(1 / (1 + k) - 0.5) * np.ones(7)
        dm, dgm, dpm = siso_disk_margins(st)
        assert dm == pytest.approx(2 * (1 + k) / abs(1 - k), rel=1e-14)
        if dm < 2:
            assert dgm == pytest.approx(20 * math.log10((1 + dm / 2) / (1 - dm / 2)), rel=1e-12)
            gmin, gmax = (1 - dm / 2) / (1 + dm / 2), (1 + dm / 2) / (1 - dm / 2)
            assert dpm == pytest.approx(math.degrees(math.acos((1 + gmin * gmax) / (gmin + gmax))), rel=1e-12)
        else:
            assert dgm == math.inf
        loop = control.ss([[0.0]], [[0.0]], [[0.0]], [[k]], 0.01)
        assert (dm, dgm, dpm) == pytest.approx(tuple(control.disk_margins(loop, np.logspace(-1, 2, 7))), rel=1e-13)
    assert siso_disk_margins(np.array([0.5, np.nan])) is None  # the caller then asks python-control
