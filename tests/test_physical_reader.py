"""SphereModel.physical_reader: to_physical on buffers (the output-feedback loop converts the plant's
state and the estimate with it twice a sample) gives exactly what to_physical gives, on every chart,
with the CMG pair's extra states, and refuses a state of the wrong size as it does."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import spherectl as sc
from spherectl.model.charts import CHARTS


def _same(a, b):
    for field in dataclasses.fields(a):
        np.testing.assert_array_equal(np.asarray(getattr(a, field.name)), np.asarray(getattr(b, field.name)),
                                      err_msg=field.name)


@pytest.mark.parametrize("chart", sorted(CHARTS))
def test_reader_equals_to_physical_on_every_chart(chart):
    model = sc.build_model(sc.ModelSpec(chart=chart))
    params = sc.preset().replace(pendulum_mass=12.5)
    reader = model.physical_reader(params)
    rng = np.random.default_rng(3)
    base = sc.InitialCondition(speed=2.0, lean_deg=7.0).state(model, params)
    for _ in range(5):
        x = base + 0.05 * rng.standard_normal(base.size)
        _same(reader(x), model.to_physical(x, params))
    with pytest.raises(ValueError, match="x has 3 entries"):
        reader(np.zeros(3))


def test_reader_carries_the_gimbal_and_rotor_states():
    model = sc.build_model(sc.ModelSpec(chart="simulation", cmg="torque"))
    params = sc.preset()
    x, c = np.linspace(0.1, 0.9, model.nx), np.array([2e-3, 1e-3])  # the rotors' inertias [kg m^2]
    s = model.physical_reader(params, c)(x)
    _same(s, model.to_physical(x, params, c))
    assert s.gimbal_angle == x[model.index("gimbal_angle")] and s.flywheel_spin[1] == x[model.index("flywheel_2_spin")]
