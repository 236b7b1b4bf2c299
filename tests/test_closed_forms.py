"""The general robot's small-oscillation closed forms (spherectl.model.closed_forms, issue 15) against an
independent route: the eigenvalues of the CasADi model linearised at the hanging rest, for RoboBall
(hub, no shell offset), a made-up robot with a hub and an axial shell centre-of-mass offset, and the
thesis robot; and their reduction to the one-stage formulas written out here by hand."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from spherectl.exceptions import ParameterError
from spherectl.model import closed_forms as cf
from spherectl.model.params import preset
from spherectl.model.sphere import ModelSpec, build_model
from spherectl.simulation import thesis_checks
from spherectl.simulation.scenarios import fixed_pendulum_damping_ratio, fixed_pendulum_rocking_frequency, run_scenario

MADE_UP = preset("thesis").replace(
    hub_mass=3.1, hub_offset=0.07, hub_inertia=(0.031, 0.042, 0.017), shell_com_offset=(0.0, 0.0, -0.04),
    pendulum_inertia=(0.23, 0.31, 0.12))
"""A robot unlike either preset: heavy hub, unequal bob inertias, the shell's centre of mass 4 cm low."""


def _undamped(p):
    return thesis_checks.undamped(p).replace(drive_coulomb=0.0, tilt_coulomb=0.0, drive_stiction=0.0,
                                             tilt_stiction=0.0)


def _frequencies(params, chart, drive, tilt) -> np.ndarray:
    """Sorted imaginary parts (> 0) of the linearised model's eigenvalues at the zero state."""
    model = build_model(ModelSpec(chart=chart, drive=drive, tilt=tilt))
    x = ca.SX.sym("x", model.nx)
    xdot = model.dynamics(x, ca.DM.zeros(len(model.inputs)), _undamped(params).to_vector(),
                          ca.DM.zeros(len(model.constants)))
    jac = np.array(ca.Function("j", [x], [ca.jacobian(xdot, x)])(np.zeros(model.nx)))
    eig = np.linalg.eigvals(jac)
    return np.sort(eig.imag[eig.imag > 1e-6])


def _nearest(freqs, value):
    return float(freqs[np.argmin(np.abs(freqs - value))])


ROBOTS = {"roboball": preset("roboball"), "made_up": MADE_UP, "thesis": preset("thesis")}


@pytest.mark.parametrize("name", list(ROBOTS))
def test_stand_swings_match_the_linearised_stand_chart(name):
    p = ROBOTS[name]
    drive = _frequencies(p, "stand", "passive", "locked")
    tilt = _frequencies(p, "stand", "locked", "passive")
    assert drive.size == 1 and tilt.size == 1
    assert drive[0] == pytest.approx(cf.stand_drive_frequency(p), rel=1e-9)
    assert tilt[0] == pytest.approx(cf.stand_tilt_frequency(p), rel=1e-9)


@pytest.mark.parametrize("name", list(ROBOTS))
def test_ground_modes_match_the_linearised_analysis_chart(name):
    p = ROBOTS[name]
    free = _frequencies(p, "analysis", "passive", "locked")
    assert _nearest(free, cf.pitch_wobble_frequency(p)) == pytest.approx(cf.pitch_wobble_frequency(p), rel=1e-9)
    assert _nearest(free, cf.rocking_frequency(p)) == pytest.approx(cf.rocking_frequency(p), rel=1e-9)
    fixed = _frequencies(p, "analysis", "locked", "locked")
    assert _nearest(fixed, cf.fixed_pendulum_frequency(p)) == pytest.approx(cf.fixed_pendulum_frequency(p),
                                                                              rel=1e-9)


def test_low_shell_com_makes_the_rolling_mode_oscillate():
    """With cz < 0 the free rolling (0 without offset) becomes a second pitch oscillation, both roots
    in the linearised model; without the offset it is the neutral mode."""
    low, high = cf.pitch_wobble_frequencies(MADE_UP)
    assert low > 0.1
    free = _frequencies(MADE_UP, "analysis", "passive", "locked")
    assert _nearest(free, low) == pytest.approx(low, rel=1e-9)
    assert cf.pitch_wobble_frequencies(MADE_UP.replace(shell_com_offset=(0.0, 0.0, 0.0)))[0] == 0.0


def test_hub_and_offset_matter():
    """The one-stage formulas are wrong for RoboBall by far more than the tests' 1e-9: a model or a
    closed form that dropped the hub would fail the tests above."""
    p = preset("roboball")
    one_stage = p.replace(hub_mass=0.0, hub_inertia=(0.0, 0.0, 0.0))
    assert abs(cf.stand_drive_frequency(p) / cf.stand_drive_frequency(one_stage) - 1) > 0.01
    assert abs(cf.rocking_frequency(p) / cf.rocking_frequency(one_stage) - 1) > 1e-3
    q = MADE_UP
    assert abs(cf.fixed_pendulum_frequency(q) / cf.fixed_pendulum_frequency(q.replace(shell_com_offset=(0, 0, 0)))
               - 1) > 0.01


def test_reduce_to_the_one_stage_formulas():
    """No hub, no offset: the thesis's formulas, written out independently here."""
    p = preset("thesis")
    ms, mp, r, d, g = p.shell_mass, p.pendulum_mass, p.shell_radius, p.pendulum_offset, p.gravity
    isx, isy, _ = p.shell_inertia
    ipx, ipy, _ = p.pendulum_inertia
    assert cf.stand_drive_frequency(p) == pytest.approx(math.sqrt(mp * g * d / (ipy + mp * d * d)), rel=1e-14)
    assert cf.stand_tilt_frequency(p) == pytest.approx(math.sqrt(mp * g * d / (ipx + mp * d * d)), rel=1e-14)
    m11, m22, m12 = (ms + mp) * r * r + isy, mp * d * d + ipy, -mp * r * d
    assert cf.pitch_wobble_frequency(p) == pytest.approx(math.sqrt(mp * g * d * m11 / (m11 * m22 - m12 ** 2)),
                                                         rel=1e-12)
    assert cf.rocking_frequency(p) == pytest.approx(
        math.sqrt(mp * g * d / (ms * r * r + isx + mp * (r - d) ** 2 + ipx)), rel=1e-14)
    assert fixed_pendulum_rocking_frequency(p) == pytest.approx(
        math.sqrt(mp * g * d / (ms * r * r + isy + mp * (r - d) ** 2 + ipy)), rel=1e-14)
    inertia = ms * r * r + isy + mp * (r - d) ** 2 + ipy
    assert fixed_pendulum_damping_ratio(p) == pytest.approx(
        p.rolling_damping * r * r / (2 * math.sqrt(mp * g * d * inertia)), rel=1e-12)


def test_off_axis_shell_com_is_refused_with_a_named_field():
    p = MADE_UP.replace(shell_com_offset=(0.01, 0.0, -0.04))
    for fn in (cf.pitch_wobble_frequency, cf.rocking_frequency, cf.fixed_pendulum_frequency):
        with pytest.raises(ParameterError, match="shell_com_offset"):
            fn(p)


def test_pendulum_period_check_passes_for_roboball_with_its_hub():
    """The report's closed-form period check (held shell, large amplitude) on the two-stage robot: the
    simulated period within 0.2 % of the compound pendulum's amplitude-corrected period, and that
    period 1 % or more away from the bob-alone formula's (so the check can tell them apart)."""
    p = preset("roboball")
    res = thesis_checks.pendulum_period(p)
    f = res.figures
    assert f["relative_error_vs_amplitude_corrected"] < 2e-3
    bob_alone = 2 * math.pi * math.sqrt((p.pendulum_inertia[1] + p.pendulum_mass * p.pendulum_offset ** 2)
                                        / (p.pendulum_mass * p.gravity * p.pendulum_offset))
    assert abs(f["small_amplitude_formula_s"] / bob_alone - 1) > 0.01
    small = thesis_checks.small_oscillations(p)
    assert small.passed, small.figures


def test_wobble_scenario_on_roboball_meets_its_closed_forms():
    """The thesis 5.3.3 rocking scenario on RoboBall (hub, no rolling damping): the rocking frequency is
    the fixed-pendulum closed form with the hub (2e-3), and the damping ratio the closed form's 0 (an
    absolute 1e-4: a relative tolerance of a zero reference failed the report's criterion)."""
    p = preset("roboball")
    figures = {f.name: f for f in run_scenario("wobble", p).figures}
    assert figures["rocking_frequency"].reference == pytest.approx(cf.fixed_pendulum_frequency(p), rel=1e-12)
    assert figures["rocking_frequency"].passed
    assert figures["damping_ratio"].reference == 0.0 and figures["damping_ratio"].passed
    damped = p.replace(rolling_damping=3.0)
    figures = {f.name: f for f in run_scenario("wobble", damped).figures}
    assert figures["damping_ratio"].reference > 0.01 and figures["damping_ratio"].passed
