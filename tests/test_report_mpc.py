"""The report's MPC section shows why the MPC exists: in the limit scenarios the saturated LQR breaks
the tilt and pendulum-pitch limits and the MPC keeps them (README results table), on the page as a
grid and dotted-limit figures."""

from __future__ import annotations

import pytest

import spherectl as sc
from spherectl.report import ReportSettings
from spherectl.report import stages as st
from spherectl.report.html import _controller


class _Quiet:
    def total(self, n):
        pass

    def step(self, text=""):
        pass


@pytest.fixture(scope="module")
def mpc_output():
    settings = ReportSettings.quick(scenarios=("cruise_lean",), limit_scenarios=True, stability_speeds=(0.0, 6.0, 4))
    return st.mpc_stage(sc.preset("thesis"), settings, _Quiet())


def test_mpc_keeps_the_limits_the_lqr_breaks(mpc_output):
    runs = mpc_output.data["limit_scenarios"]
    assert set(runs) == {"tilt_limit_turn", "torque_limit_acceleration", "pendulum_swing"}
    limits = mpc_output.data["design"]["limits"]
    for name, pair in runs.items():
        assert pair["mpc"]["hard_limits_honoured"], (name, pair["mpc"]["violations"])
        assert pair["mpc"]["peak_tilt_deg"] <= limits["tilt_deg"] + 1e-9
        assert pair["mpc"]["peak_pendulum_pitch_deg"] <= limits["pendulum_pitch_deg"] + 1e-9
    # the saturated LQR goes past the pendulum-pitch limit in the pendulum swing (README: 58 and 76 deg)
    assert runs["pendulum_swing"]["lqr"]["peak_pendulum_pitch_deg"] > limits["pendulum_pitch_deg"] + 5
    assert not runs["pendulum_swing"]["lqr"]["hard_limits_honoured"]
    by = {c["name"]: c for c in mpc_output.criteria}
    assert all(by[f"MPC limits {n}"]["passed"] for n in runs)
    names = [i.name for i in mpc_output.images]
    assert {f"limits_{n}" for n in runs} <= set(names)


def test_limit_grid_on_the_page(mpc_output):
    page = _controller(mpc_output.data)
    assert "Limit scenarios" in page
    assert page.count("<td>LQR</td>") == 3 and page.count("<td>MPC</td>") == 3
    assert "peak pendulum pitch [deg]" in page
