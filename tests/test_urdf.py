"""URDF import (issue 15 item 2): RoboBall's file, frame conventions, round trip, named errors."""

from __future__ import annotations

import math
import subprocess
import sys
from importlib.resources import files

import numpy as np
import pytest

import spherectl as sc
from spherectl.model.urdf import import_urdf, parse_mapping, to_urdf

ROBOBALL = files("spherectl.data") / "roboball" / "RoboBall_URDF.urdf"


def test_roboball_preset_is_the_shipped_urdf():
    imported = import_urdf(ROBOBALL)
    # the preset adds one assumption to the URDF: a spin damping (without it no LQR exists at rest)
    assert imported.params.replace(spin_damping=0.5) == sc.preset("roboball")
    assert imported.params.spin_damping == 0.0
    p = imported.params
    # the README's table, and what it implies
    assert (p.shell_mass, p.hub_mass, p.pendulum_mass) == (16.53649, 2.77934, 22.03)
    assert (p.hub_offset, p.pendulum_offset, p.shell_radius) == (0.05, 0.095, 0.305)
    assert (p.tilt_lower, p.tilt_upper) == (-1.57, 1.0)
    assert p.total_mass == pytest.approx(41.34583)
    assert imported.joint_signs == {"drive": 1.0, "steer": 1.0}
    text = "\n".join(imported.assumptions)
    assert "{'y': 0.0033714} m dropped" in text and "alpha = +1 * q_drive" in text
    assert "no <dynamics>" in text and "spin_damping = 0" in text


def _variant(tmp_path, old, new):
    path = tmp_path / "robot.urdf"
    text = ROBOBALL.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    return path


def test_joint_axis_signs_follow_the_urdf_convention(tmp_path):
    # drive axis +y with the hub as parent: the shell turns by +q about y, the hub by -q: alpha = -q
    flipped = import_urdf(_variant(tmp_path, 'xyz="0 -1 0"', 'xyz="0 1 0"'))
    assert flipped.joint_signs["drive"] == -1.0
    # steer axis -x: beta = -q and the limits mirror
    steer = import_urdf(_variant(tmp_path, 'xyz="1 0 0" />', 'xyz="-1 0 0" />'))
    assert steer.joint_signs["steer"] == -1.0
    assert (steer.params.tilt_lower, steer.params.tilt_upper) == (-1.0, 1.57)


def test_round_trip_of_every_field_a_urdf_holds(tmp_path):
    rng = np.random.default_rng(15)
    for _ in range(3):
        a, b, c = rng.uniform(0.2, 1.0, 3)
        p = sc.preset("roboball").replace(
            spin_damping=0.0, shell_mass=rng.uniform(5, 20), shell_radius=rng.uniform(0.2, 0.4), shell_inertia=(b + c, a + c, a + b),
            pendulum_mass=rng.uniform(5, 30), pendulum_offset=rng.uniform(0.02, 0.15),
            hub_mass=rng.uniform(0.5, 3), hub_offset=rng.uniform(-0.05, 0.1),
            hub_inertia=(0.02 * (b + c), 0.02 * (a + c), 0.02 * (a + b)),
            shell_com_offset=tuple(rng.uniform(-0.01, 0.01, 3)), drive_damping=rng.uniform(0, 1),
            tilt_damping=rng.uniform(0, 1), drive_coulomb=rng.uniform(0, 1), tilt_coulomb=rng.uniform(0, 1),
            tilt_lower=-rng.uniform(0.5, 1.5), tilt_upper=rng.uniform(0.5, 1.5))
        path = tmp_path / "rt.urdf"
        path.write_text(to_urdf(p))
        back = import_urdf(path)
        assert back.params == p
        assert back.joint_signs == {"drive": 1.0, "steer": 1.0}


@pytest.mark.parametrize("old,new,match", [
    ('<link  name="pitch_center">', '<link  name="hub_x">', r"no link 'pitch_center' for the hub .* --urdf-map hub=NAME"),
    ('xyz="0 -1 0"', 'xyz="0 0 1"', r"joint 'drive' \(drive\) axis = \[0.0, 0.0, 1.0\] is not allowed: it must be \+-y"),
    ('<joint name="steer"\n    type="revolute">\n    <origin\n      xyz="0 0 0"',
     '<joint name="steer"\n    type="revolute">\n    <origin\n      xyz="0 0 0.1"',
     r"joint 'steer' \(steer\) origin xyz = \[0.0, 0.0, 0.1\] is not allowed"),
    ('ixy = "0.0"\n        iyz = "0.0"\n        izy = "0.0"/>\n    </inertial>\n    <visual>\n      <origin\n        xyz="0 0 0"\n'
     '        rpy="-1.57 0 0" />\n      <geometry>\n        <box size="0.15 0.1 0.15"/>',
     'ixy = "0.01"\n        iyz = "0.0"\n        izy = "0.0"/>\n    </inertial>\n    <visual>\n      <origin\n        xyz="0 0 0"\n'
     '        rpy="-1.57 0 0" />\n      <geometry>\n        <box size="0.15 0.1 0.15"/>',
     r"link 'pitch_center' products of inertia \{'ixy': 0.01\} are not allowed"),
])
def test_urdf_errors_name_the_element_the_value_and_what_is_allowed(tmp_path, old, new, match):
    with pytest.raises(sc.ParameterError, match=match):
        import_urdf(_variant(tmp_path, old, new))


def test_mapping_errors():
    assert parse_mapping(["hub=pitch"])["hub"] == "pitch"
    with pytest.raises(sc.ParameterError, match=r"role 'wheel' is not allowed; roles: shell, hub"):
        parse_mapping(["wheel=x"])
    with pytest.raises(sc.ParameterError, match=r"must look like ROLE=NAME"):
        parse_mapping(["hub"])


def test_cli_params_from_urdf_writes_a_loadable_file(tmp_path):
    out = tmp_path / "robot.toml"
    run = subprocess.run([sys.executable, "-m", "spherectl", "params", "--from-urdf", str(ROBOBALL), "--out", str(out),
                          "--set", "tilt_coulomb=0.5"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "# from" in run.stdout and "dropped" in run.stdout
    assert sc.load_params(out) == sc.preset("roboball").replace(tilt_coulomb=0.5, spin_damping=0.0)
    bad = subprocess.run([sys.executable, "-m", "spherectl", "params", "--from-urdf", str(tmp_path / "none.urdf")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "cannot read URDF" in bad.stderr
    assert math.isfinite(sc.preset("roboball").com_displacement)
