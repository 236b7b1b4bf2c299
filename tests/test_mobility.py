"""Mobility limits of thesis 2.6: closed forms, the figure 2-16 volume fractions, the prototype's figures."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import quad

import spherectl as sc
from spherectl.fileio import JSON_CONVENTIONS


@pytest.mark.parametrize("ratio", [0.1, 1 / 3, 0.5, 2 / 3, 0.9])
def test_limits_have_the_geometry_of_figure_2_17(ratio):
    r = 0.37
    x = ratio * r
    incline = sc.max_incline(x, r)
    # the CM right above the contact: its offset along the slope is R sin(theta)
    assert r * math.sin(incline) == pytest.approx(x, rel=1e-12)
    h = sc.max_step_from_rest(x, r)
    # the edge of a step h is sqrt(R^2 - (R - h)^2) ahead of the centre: exactly x at the limit
    assert math.sqrt(r**2 - (r - h) ** 2) == pytest.approx(x, rel=1e-10)


def test_thesis_values_at_half_radius():
    assert math.degrees(sc.max_incline(0.5, 1.0)) == pytest.approx(30.0, rel=1e-12)
    assert sc.max_step_from_rest(0.5, 1.0) == pytest.approx(1.0 - math.sqrt(3.0) / 2.0, rel=1e-12)
    # the thesis prints 0.14 R; eq. 2.2 gives 0.134 R
    assert round(sc.max_step_from_rest(0.5, 1.0), 3) == 0.134


@pytest.mark.parametrize("ratio", [0.05, 1 / 3, 0.5, 2 / 3, 0.95])
def test_cap_centroid_against_quadrature_and_cap_height_against_the_quadratic(ratio):
    r = 2.0
    x = ratio * r
    h = sc.cap_height_for_displacement(x, r)
    # centroid depth of the cap by direct quadrature of pi (R^2 - z^2) over R - h <= z <= R
    area = lambda z: math.pi * (r * r - z * z)
    moment = quad(lambda z: z * area(z), r - h, r, epsabs=0, epsrel=1e-13)[0]
    volume = quad(area, r - h, r, epsabs=0, epsrel=1e-13)[0]
    assert moment / volume == pytest.approx(x, rel=1e-9)
    assert volume / (4.0 / 3.0 * math.pi * r**3) == pytest.approx(sc.usable_volume_fraction(x, r), rel=1e-9)
    # 3 (2 - u)^2 = 4 k (3 - u) with u = h / R: the root below 2 of a quadratic
    a, b, c = 3.0, -12.0 + 4.0 * ratio, 12.0 - 12.0 * ratio
    u = (-b - math.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert h / r == pytest.approx(u, rel=1e-9)


def test_volume_fractions_of_figure_2_16():
    computed = {k: sc.usable_volume_fraction(k, 1.0) for k in (1 / 3, 1 / 2, 2 / 3)}
    # the thesis's 56 %, 34 %, 16 % are these, rounded to whole percent
    assert [round(100 * v) for v in computed.values()] == [56, 34, 16]
    assert computed[1 / 3] == pytest.approx(0.556181, rel=1e-5)
    assert computed[1 / 2] == pytest.approx(0.341055, rel=1e-5)
    assert computed[2 / 3] == pytest.approx(0.163763, rel=1e-5)
    assert sc.usable_volume_fraction(0.0, 1.0) == 1.0
    assert sc.usable_volume_fraction(0.075, 0.25) == pytest.approx(sc.usable_volume_fraction(0.3, 1.0), rel=1e-10)


def test_prototype_limits_reproduce_3_2_2():
    params = sc.preset("prototype")
    limits = sc.mobility_limits(params)
    assert limits.com_displacement == pytest.approx(0.08, rel=1e-12)
    assert limits.max_incline_deg == pytest.approx(math.degrees(math.asin(0.08 / 0.23)), rel=1e-12)
    assert round(limits.max_incline_deg) == 20
    assert round(100 * limits.max_step, 1) == 1.4
    assert round(limits.max_step_ratio, 2) == 0.06
    # at x = R/3 exactly (0.0767 m) the step is 0.057 R = 1.32 cm: the thesis's 1.4 cm is x = 0.08 m
    assert sc.max_step_from_rest(0.23 / 3, 0.23) == pytest.approx(0.013154, rel=1e-4)
    # a robot's limits follow its parameters
    heavier = sc.mobility_limits(params.replace(pendulum_mass=20.0))
    assert heavier.com_displacement == pytest.approx(20 * params.pendulum_offset / 23.0, rel=1e-12)
    assert heavier.max_step > limits.max_step


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: sc.max_incline(0.3, 0.25), r"displacement = 0.3 m must satisfy 0 <= displacement < radius = 0.25"),
        (lambda: sc.max_step_from_rest(-0.01, 0.25), r"displacement = -0.01 m must satisfy"),
        (lambda: sc.usable_volume_fraction(0.1, 0.0), r"radius = 0.0 m must be a finite number > 0"),
        (lambda: sc.cap_centroid_depth(0.6, 0.25), r"cap_height = 0.6 m must satisfy 0 < cap_height <= 2 \* radius"),
        (lambda: sc.max_incline(float("nan"), 1.0), r"displacement = nan m must satisfy"),
    ],
)
def test_errors(call, message):
    with pytest.raises(sc.ParameterError, match=message):
        call()


def test_plots_mark_the_robot(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    limits = sc.mobility_limits(sc.preset("prototype"))
    fig = sc.plot_mobility_limits(limits)
    labels = [line.get_label() for ax in fig.axes for line in ax.lines]
    assert any("this robot, x = 0.348 R" in label for label in labels)
    fig = sc.plot_limit_geometry(limits.com_displacement, limits.shell_radius)
    assert "1.44 cm" in fig.axes[1].get_title()
    path = sc.write_json_atomic({"a": np.float64(1.0).item()}, tmp_path / "sub" / "x.json")
    # the JSON conventions (docs/json.md) are named first, then the data
    assert path.read_text().strip() == '{\n  "conventions": ' + json.dumps(JSON_CONVENTIONS) + ',\n  "a": 1.0\n}'
    assert not list(path.parent.glob(".*tmp"))
