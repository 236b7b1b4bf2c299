"""The simulator's event values in one pass (``Simulator._all_event_values``) are, bit for bit, the
values of its event functions one by one (``_event_functions``, which the event location and the
scipy route use), for every combination of events."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

import spherectl as sc


@pytest.mark.parametrize("lean, pendulum, tilt", list(itertools.product((None, 25.0), (None, 60.0), (False, True))))
def test_all_event_values_are_the_event_functions_values(lean, pendulum, tilt):
    params = dataclasses.replace(sc.preset(), tilt_stop_stiffness=50.0)  # > 0: the tilt stops' events exist
    model = sc.build_model(sc.ModelSpec(chart="simulation"))
    options = sc.SimulationOptions(lean_limit_deg=lean, pendulum_limit_deg=pendulum, tilt_stop_events=tilt)
    sim = sc.Simulator(model, params, options=options)
    events = sim._event_functions()
    sim._events = events
    assert len(events) == (lean is not None) + (pendulum is not None) + 2 * tilt
    rng = np.random.default_rng(7)
    base = sc.InitialCondition(speed=2.0, lean_deg=5.0, tilt_deg=3.0).state(model, params)
    for _ in range(200):
        x = base + rng.normal(scale=0.3, size=base.shape)  # an unnormalised quaternion too
        fused = sim._all_event_values(x)
        one_by_one = tuple(g(x) for _, g in events)
        assert len(fused) == len(one_by_one)
        assert all(a == b and np.signbit(a) == np.signbit(b) for a, b in zip(fused, one_by_one))
