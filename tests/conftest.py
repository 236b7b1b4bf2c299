"""Shared fixtures and state generators for the tests."""

from __future__ import annotations

import numpy as np
import pytest

import spherectl as sc
from spherectl.model.rotations import np_quat_to_matrix


@pytest.fixture
def thesis() -> sc.RobotParams:
    return sc.preset("thesis")


@pytest.fixture
def imu_design_variant(tmp_path):
    """``write(old, new)``: ``controllers/lqr_cruise_imu.toml`` with *old* (which must be there) replaced by
    *new*, written to ``tmp_path / "bad.toml"``; returns that path (the bad-field tests of its tables)."""
    text = open("controllers/lqr_cruise_imu.toml").read()

    def write(old: str, new: str):
        assert old in text, old
        path = tmp_path / "bad.toml"
        path.write_text(text.replace(old, new))
        return path

    return write


@pytest.fixture(scope="session")
def model() -> sc.SphereModel:
    """The simulation-chart model with torque drive and tilt (what the controllers run on)."""
    return sc.build_model(sc.ModelSpec(chart="simulation"))


def random_physical_state(rng: np.random.Generator, *, rate: float = 3.0) -> sc.PhysicalState:
    """A random chart-free state whose analysis (lean) and thesis (ZYX theta) angles stay more
    than 15 degrees from their singularities."""
    from spherectl.model.rotations import np_euler_zxy, np_euler_zyx

    while True:
        rot = np_quat_to_matrix(rng.normal(size=4))
        lean = np_euler_zxy(rot)[1]
        theta = np_euler_zyx(rot)[1]
        if abs(lean) < np.radians(75) and abs(theta) < np.radians(75):
            break
    return sc.PhysicalState(
        centre=rng.uniform(-1, 1, 2),
        shell_rotation=rot,
        shell_omega=rng.uniform(-rate, rate, 3),
        alpha=rng.uniform(-1.2, 1.2),
        beta=rng.uniform(-0.8, 0.8),
        alpha_dot=rng.uniform(-rate, rate),
        beta_dot=rng.uniform(-rate, rate),
    )


def random_params(rng: np.random.Generator) -> sc.RobotParams:
    """A random valid parameter set with an axisymmetric shell and an anisotropic pendulum."""
    r = rng.uniform(0.15, 0.4)
    ixs = rng.uniform(0.05, 0.3)
    iys = rng.uniform(0.05, 2 * ixs)
    ip = np.sort(rng.uniform(0.2, 2.0, 3))
    ip[2] = min(ip[2], ip[0] + ip[1])
    ip = rng.permutation(ip)
    return sc.RobotParams(
        shell_mass=rng.uniform(0.5, 5), shell_radius=r, shell_inertia=(ixs, iys, ixs),
        pendulum_mass=rng.uniform(2, 20), pendulum_offset=rng.uniform(0.1, 0.8) * r,
        pendulum_inertia=tuple(ip), gravity=9.81, drive_damping=rng.uniform(0, 0.5),
        tilt_damping=rng.uniform(0, 0.5), rolling_damping=rng.uniform(0, 1), spin_damping=rng.uniform(0, 10),
    )
