"""RobotParams: presets, TOML round trip, --set parsing and every validation error path."""

from __future__ import annotations

import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.model.params import apply_assignments, parse_assignment


def test_thesis_preset_is_appendix_c(thesis):
    assert thesis.to_vector()[:15].tolist() == [1.0, 0.25, 0.25, 0.15, 0.25, 15.0, 0.1, 2.0, 2.0, 3.0, 9.81,
                                                0.1, 0.1, 0.2, 10.0]
    # the real-robot extension (issue 15) at its defaults: no hub, centred shell mass, no friction
    # beyond the viscous, no end stops
    assert thesis.to_vector()[15:].tolist() == [0.0] * 12 + [0.01, 0.1, -math.pi, math.pi, 0.0, 0.0]
    assert len(sc.PARAM_NAMES) == thesis.to_vector().size
    assert thesis.axisymmetric_shell


def test_prototype_preset_matches_chapter_3_2():
    p = sc.preset("prototype")
    assert p.total_mass == pytest.approx(15.0)
    assert 2 * p.shell_radius == pytest.approx(0.46)
    assert p.com_displacement == pytest.approx(0.08, rel=1e-12)


def test_toml_round_trip(tmp_path, thesis):
    changed = thesis.replace(pendulum_inertia=(0.5, 0.6, 0.7), spin_damping=2.5)
    path = sc.save_params(changed, tmp_path / "robot.toml")
    assert sc.load_params(path) == changed


def test_toml_file_over_a_preset(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text('preset = "thesis"\npendulum_mass = 12.0\n')
    assert sc.load_params(path) == sc.preset().replace(pendulum_mass=12.0)


def test_set_assignments(thesis):
    p = apply_assignments(thesis, ["pendulum_inertia=0.05,0.05,0.05", "shell_mass=2"])
    assert p.pendulum_inertia == (0.05, 0.05, 0.05) and p.shell_mass == 2.0
    assert parse_assignment("gravity = 1.62") == ("gravity", 1.62)


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"shell_mass": 0.0}, r"shell_mass = 0.0 is not allowed: it must be > 0"),
        ({"pendulum_mass": -1.0}, r"pendulum_mass = -1.0 .* must be > 0"),
        ({"shell_radius": 0.0}, r"shell_radius = 0.0 .* must be > 0"),
        ({"gravity": math.nan}, r"gravity = nan is not allowed: it must be a finite number"),
        ({"shell_mass": math.inf}, r"shell_mass = inf .* finite"),
        ({"spin_damping": -0.1}, r"spin_damping = -0.1 .* must be >= 0"),
        ({"shell_inertia": (0.25, 0.0, 0.25)}, r"shell_inertia\[1\] = 0.0 .* inertias must be > 0"),
        ({"pendulum_inertia": (1.0, 1.0, 3.0)}, r"pendulum_inertia = \(1.0, 1.0, 3.0\) violates the triangle "
                                                 r"inequality Ixx \+ Iyy >= Izz"),
        ({"pendulum_inertia": (3.0, 1.0, 1.0)}, r"triangle inequality Iyy \+ Izz >= Ixx"),
        ({"pendulum_offset": 0.25}, r"pendulum_offset = 0.25 m puts the pendulum's centre of mass outside"),
        ({"pendulum_offset": -0.01}, r"pendulum_offset = -0.01 is not allowed"),
        ({"shell_mass": "1"}, r"shell_mass = '1' is a str; it must be a real number"),
        ({"shell_mass": True}, r"shell_mass = True is a bool"),
        ({"shell_inertia": (0.1, 0.1)}, r"shell_inertia = \(0.1, 0.1\) must be three numbers .* got 2"),
        ({"shell_inertia": 0.1}, r"shell_inertia = 0.1 must be three numbers"),
        ({"shell_inertia": (0.1, "a", 0.1)}, r"shell_inertia\[1\] = 'a' is a str"),
        ({"pendulum_mas": 1.0}, r"unknown parameter 'pendulum_mas' \(did you mean 'pendulum_mass'\?\)"),
    ],
)
def test_validation_errors(thesis, changes, match):
    with pytest.raises(sc.ParameterError, match=match):
        thesis.replace(**changes)


def test_parameter_error_is_a_value_error():
    assert issubclass(sc.ParameterError, ValueError)


def test_unknown_preset():
    with pytest.raises(sc.ParameterError, match=r"unknown preset 'thesi' \(did you mean 'thesis'\?\)"):
        sc.preset("thesi")


@pytest.mark.parametrize(
    "text, match",
    [
        ('preset = "thesis"\nshel_mass = 2.0\n', r"unknown parameter 'shel_mass' .* \(did you mean 'shell_mass'\?\)"),
        ('shell_mass = 2.0\n', r"is missing shell_radius, shell_inertia"),
        ('shell_mass = = 2\n', r"is not valid TOML"),
        ('preset = "thesis"\nshell_inertia = [0.1, 0.1]\n', r"shell_inertia = \[0.1, 0.1\] must be three"),
        ('preset = "thesis"\nshell_mass = "heavy"\n', r"shell_mass = 'heavy' is a str"),
        ('preset = 3\n', r"preset = 3 must be a preset name"),
        ('[robot]\npreset = "thesis"\n[other]\nx = 1\n', r"stand outside the \[robot\] table"),
    ],
)
def test_file_errors(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(sc.ParameterError, match=match):
        sc.load_params(path)


def test_missing_file(tmp_path):
    with pytest.raises(sc.ParameterError, match=r"does not exist"):
        sc.load_params(tmp_path / "nope.toml")


@pytest.mark.parametrize(
    "text, match",
    [
        ("pendulum_mass", r"must look like field=value"),
        ("pendulum_mas=3", r"unknown parameter 'pendulum_mas' \(did you mean 'pendulum_mass'\?\)"),
        ("pendulum_mass=heavy", r"'heavy' is not a number"),
        ("pendulum_inertia=1,2", r"takes three numbers Ixx,Iyy,Izz, got 2"),
        ("pendulum_mass=1,2", r"takes one number, got 2"),
    ],
)
def test_set_errors(text, match):
    with pytest.raises(sc.ParameterError, match=match):
        parse_assignment(text)


def test_replace_revalidates(thesis):
    with pytest.raises(sc.ParameterError, match="outside"):
        thesis.replace(shell_radius=0.05)
    assert np.all(thesis.replace(shell_radius=0.3).to_vector()[[0, 2]] == [1.0, 0.25])
