"""URDF import for the shell + hub + pendulum topology (issue 15 item 2).

A URDF names links and joints; :data:`DEFAULT_MAPPING` says which are which (RoboBall II's names):

=========  ================  ==============================================================
role       RoboBall name     what it must be
=========  ================  ==============================================================
shell      ``pipe_assembly`` the shell (with the axle), child or parent of the drive joint
hub        ``pitch_center``  the pendulum's first stage, turned by the drive joint only
pendulum   ``pendulum``      the bob, child of the steer joint (parent: the hub)
drive      ``drive``         revolute/continuous joint between hub and shell, axis +-y
steer      ``steer``         revolute joint between hub and bob, axis +-x
contact    ``bedliner``      link whose collision sphere gives the shell radius (optional)
=========  ================  ==============================================================

Frame conventions (docs/model.md): the shell frame S has y along the axle; the drive angle
``alpha`` turns the hub relative to the shell about ``+y_S``; the tilt ``beta`` turns the bob
about the hub's ``+x``. A URDF joint's angle ``q`` turns its child relative to its parent about the
joint axis, so a drive joint whose parent is the hub and whose axis is ``(0, -1, 0)`` (RoboBall's)
turns the shell by ``-q`` about y relative to the hub: ``alpha = +q``. Every sign is worked out this
way and reported. The joints must sit at the shell centre with identity origins (the model's
joints do); inertias must be principal in the link frames and centres of mass on the model's axes:
anything dropped or assumed (off-axis centre-of-mass components, missing radius, gravity, damping
absent from the URDF) is listed in :attr:`UrdfImport.assumptions`.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from ..exceptions import ParameterError
from .params import RobotParams

__all__ = ["DEFAULT_MAPPING", "UrdfImport", "import_urdf", "parse_mapping", "to_urdf"]

DEFAULT_MAPPING: dict[str, str] = {"shell": "pipe_assembly", "hub": "pitch_center", "pendulum": "pendulum",
                                   "drive": "drive", "steer": "steer", "contact": "bedliner"}
"""Role -> URDF name, RoboBall II's (``mjoo-man/Modeling_RoboBall_with_Drake``)."""

_DROP_TOLERANCE = 1e-12


@dataclass(frozen=True)
class UrdfImport:
    """The parameters read from a URDF and what the import had to assume or drop."""

    params: RobotParams
    assumptions: list[str] = field(default_factory=list)
    source: str = ""
    joint_signs: dict[str, float] = field(default_factory=dict)
    """``{"drive": s_d, "steer": s_s}``: ``alpha = s_d q_drive``, ``beta = s_s q_steer`` for the URDF's
    joint angles (what a log of those joints needs as its sign, :mod:`spherectl.simulation.logs`)."""


def parse_mapping(items) -> dict[str, str]:
    """``["shell=body", ...]`` -> the mapping, over :data:`DEFAULT_MAPPING`; bad items name the role."""
    mapping = dict(DEFAULT_MAPPING)
    for item in items or ():
        role, sep, name = str(item).partition("=")
        role = role.strip()
        if not sep or not name.strip():
            raise ParameterError(f"--urdf-map {item!r} must look like ROLE=NAME, roles: {', '.join(DEFAULT_MAPPING)}")
        if role not in DEFAULT_MAPPING:
            raise ParameterError(f"--urdf-map role {role!r} is not allowed; roles: {', '.join(DEFAULT_MAPPING)}")
        mapping[role] = name.strip()
    return mapping


def _floats(text: str | None, n: int, what: str) -> list[float]:
    values = (text or " ".join(["0"] * n)).split()
    try:
        out = [float(v) for v in values]
    except ValueError:
        raise ParameterError(f"{what} = {text!r} must be {n} numbers") from None
    if len(out) != n:
        raise ParameterError(f"{what} = {text!r} must be {n} numbers, got {len(out)}")
    return out


def _inertial(link: ET.Element, role: str, notes: list[str]):
    """``(mass, com xyz, (ixx, iyy, izz))`` of a link, in its frame; off-diagonal terms dropped."""
    name = link.get("name")
    inertial = link.find("inertial")
    if inertial is None:
        raise ParameterError(f"URDF link {name!r} ({role}) has no <inertial>; the {role} needs a mass and inertia")
    origin = inertial.find("origin")
    xyz = _floats(origin.get("xyz") if origin is not None else None, 3, f"link {name!r} inertial origin xyz")
    rpy = _floats(origin.get("rpy") if origin is not None else None, 3, f"link {name!r} inertial origin rpy")
    if max(abs(v) for v in rpy) > _DROP_TOLERANCE:
        raise ParameterError(f"link {name!r} inertial origin rpy = {rpy} is not allowed: the principal axes must be "
                             "the link's axes (rpy = 0 0 0)")
    mass_el = inertial.find("mass")
    inertia_el = inertial.find("inertia")
    if mass_el is None or inertia_el is None:
        raise ParameterError(f"link {name!r} ({role}) needs <mass> and <inertia> in its <inertial>")
    mass = float(mass_el.get("value", "nan"))
    diag = tuple(float(inertia_el.get(k, "0")) for k in ("ixx", "iyy", "izz"))
    off = {k: float(inertia_el.get(k, "0")) for k in ("ixy", "ixz", "iyz")}
    big = {k: v for k, v in off.items() if abs(v) > 1e-3 * max(diag)}
    if big:
        raise ParameterError(f"link {name!r} products of inertia {big} are not allowed: the model takes principal "
                             "inertias in the link frame (|product| <= 1e-3 of the largest moment)")
    if any(abs(v) > _DROP_TOLERANCE for v in off.values()):
        notes.append(f"{role} ({name}): products of inertia {off} dropped (below 1e-3 of the largest moment)")
    return mass, xyz, diag


def _joint(root: ET.Element, name: str, role: str) -> ET.Element:
    for j in root.findall("joint"):
        if j.get("name") == name:
            origin = j.find("origin")
            for attr in ("xyz", "rpy"):
                v = _floats(origin.get(attr) if origin is not None else None, 3, f"joint {name!r} origin {attr}")
                if max(abs(x) for x in v) > _DROP_TOLERANCE:
                    raise ParameterError(f"joint {name!r} ({role}) origin {attr} = {v} is not allowed: the model's "
                                         "joints sit at the shell centre with aligned frames (0 0 0)")
            return j
    names = [j.get("name") for j in root.findall("joint")]
    raise ParameterError(f"URDF has no joint {name!r} for the {role} (joints: {', '.join(map(str, names))}); "
                         f"map it with --urdf-map {role}=NAME")


def _axis_sign(joint: ET.Element, index: int, role: str) -> float:
    axis = _floats(joint.find("axis").get("xyz") if joint.find("axis") is not None else "1 0 0", 3,
                   f"joint {joint.get('name')!r} axis")
    want = "xyz"[index]
    unit = [0.0, 0.0, 0.0]
    unit[index] = 1.0
    for sign in (1.0, -1.0):
        if all(abs(a - sign * u) < 1e-9 for a, u in zip(axis, unit)):
            return sign
    raise ParameterError(f"joint {joint.get('name')!r} ({role}) axis = {axis} is not allowed: it must be +-{want} "
                         f"({'0 1 0' if want == 'y' else '1 0 0'} or its negative)")


def import_urdf(path: str | Path, mapping: dict[str, str] | None = None, *, gravity: float = 9.81) -> UrdfImport:
    """Read *path* into :class:`RobotParams` (the module docstring gives the conventions)."""
    path = Path(path)
    mapping = dict(DEFAULT_MAPPING if mapping is None else mapping)
    try:
        text = path.read_text(encoding="utf-8")
        # simulator extensions (<drake:...>) often come without a namespace declaration: rename
        # prefixed tags so that a strict XML parser reads the file; they carry nothing we use
        root = ET.fromstring(re.sub(r"<(/?)([A-Za-z_][\w.-]*):", r"<\1\2_", text))
    except (OSError, UnicodeDecodeError, ET.ParseError) as exc:
        raise ParameterError(f"cannot read URDF {path}: {exc}") from None
    links = {link.get("name"): link for link in root.findall("link")}
    notes: list[str] = []

    def link(role):
        name = mapping[role]
        if name not in links:
            raise ParameterError(f"URDF has no link {name!r} for the {role} (links: {', '.join(links)}); "
                                 f"map it with --urdf-map {role}=NAME")
        return links[name]

    shell_m, shell_c, shell_i = _inertial(link("shell"), "shell", notes)
    hub_m, hub_c, hub_i = _inertial(link("hub"), "hub", notes)
    bob_m, bob_c, bob_i = _inertial(link("pendulum"), "pendulum", notes)

    drive = _joint(root, mapping["drive"], "drive")
    steer = _joint(root, mapping["steer"], "steer")
    parent = lambda j: j.find("parent").get("link")  # noqa: E731
    child = lambda j: j.find("child").get("link")  # noqa: E731
    pair = {parent(drive), child(drive)}
    if pair != {mapping["shell"], mapping["hub"]}:
        raise ParameterError(f"joint {drive.get('name')!r} (drive) joins {sorted(pair)}; it must join the shell "
                             f"{mapping['shell']!r} and the hub {mapping['hub']!r}")
    if (parent(steer), child(steer)) != (mapping["hub"], mapping["pendulum"]):
        raise ParameterError(f"joint {steer.get('name')!r} (steer) has parent {parent(steer)!r} and child "
                             f"{child(steer)!r}; it must be hub {mapping['hub']!r} -> pendulum {mapping['pendulum']!r}")
    # alpha turns the hub relative to the shell about +y: a joint turning the child about +-y by q
    drive_sign = _axis_sign(drive, 1, "drive") * (1.0 if child(drive) == mapping["hub"] else -1.0)
    notes.append(f"drive: alpha = {drive_sign:+g} * q_{drive.get('name')} (axis {drive.find('axis').get('xyz')}, "
                 f"parent {parent(drive)}, child {child(drive)}; alpha turns the hub about the shell's +y)")
    steer_sign = _axis_sign(steer, 0, "steer")
    notes.append(f"steer: beta = {steer_sign:+g} * q_{steer.get('name')} (axis {steer.find('axis').get('xyz')})")

    limit = steer.find("limit")
    lower, upper = -math.pi, math.pi
    if steer.get("type") == "revolute" and limit is not None:
        lo, up = float(limit.get("lower", "-3.141592653589793")), float(limit.get("upper", "3.141592653589793"))
        lower, upper = sorted((steer_sign * lo, steer_sign * up))
        notes.append(f"steer limits [{lo:g}, {up:g}] rad -> tilt_lower = {lower:g}, tilt_upper = {upper:g}; the end-stop "
                     "stiffness and damping are not in the URDF: tilt_stop_stiffness = 0 (stops off) until fitted")

    # centres of mass on the model's axes: hub and bob below the joint (-z), the shell's anywhere
    for role, c in (("hub", hub_c), ("pendulum", bob_c)):
        dropped = {a: v for a, v in zip("xy", c[:2]) if abs(v) > _DROP_TOLERANCE}
        if dropped:
            notes.append(f"{role}: centre-of-mass components {dropped} m dropped (the model puts it on the {role}'s "
                         f"-z axis); kept z = {c[2]:g} m")
    shell_com = tuple(shell_c)  # the shell link's frame is S at alpha = 0 (identity joint origin)

    radius = None
    contact = links.get(mapping["contact"])
    if contact is not None:
        for col in contact.findall("collision"):
            sphere = col.find("geometry/sphere")
            if sphere is not None:
                radius = float(sphere.get("radius"))
                notes.append(f"shell_radius = {radius:g} m from the collision sphere of {mapping['contact']!r}")
                break
    if radius is None:
        raise ParameterError(f"no collision sphere on link {mapping['contact']!r} (contact): the shell radius is unknown; "
                             "map the contact link with --urdf-map contact=NAME")
    damping = {}
    for role, joint in (("drive", drive), ("tilt", steer)):
        dyn = joint.find("dynamics")
        viscous = float(dyn.get("damping", "0")) if dyn is not None else 0.0
        coulomb = float(dyn.get("friction", "0")) if dyn is not None else 0.0
        damping[role] = (viscous, coulomb)
        if dyn is None:
            notes.append(f"{role} joint: no <dynamics> in the URDF: {role}_damping = 0, {role}_coulomb = 0")
    notes.append(f"gravity = {gravity:g} m/s^2; rolling_damping = 0 and spin_damping = 0 (a URDF has no contact "
                 "losses): fit them or set them")
    params = RobotParams(
        shell_mass=shell_m, shell_radius=radius, shell_inertia=shell_i, pendulum_mass=bob_m,
        pendulum_offset=-bob_c[2], pendulum_inertia=bob_i, gravity=gravity, drive_damping=damping["drive"][0],
        tilt_damping=damping["tilt"][0], rolling_damping=0.0, spin_damping=0.0, hub_mass=hub_m,
        hub_offset=-hub_c[2], hub_inertia=hub_i, shell_com_offset=shell_com, drive_coulomb=damping["drive"][1],
        tilt_coulomb=damping["tilt"][1], tilt_lower=lower, tilt_upper=upper,
    )
    return UrdfImport(params, notes, str(path), {"drive": drive_sign, "steer": steer_sign})


def to_urdf(params: RobotParams, name: str = "spherectl_robot") -> str:
    """A URDF of *params* in RoboBall's layout and conventions (the inverse of :func:`import_urdf`
    for every field a URDF holds: masses, centres of mass, inertias, radius, joint damping and
    Coulomb friction, tilt limits)."""
    def inertial(mass, xyz, inertia):
        return (f'<inertial><origin xyz="{xyz[0]!r} {xyz[1]!r} {xyz[2]!r}" rpy="0 0 0"/><mass value="{mass!r}"/>'
                f'<inertia ixx="{inertia[0]!r}" iyy="{inertia[1]!r}" izz="{inertia[2]!r}" ixy="0" ixz="0" iyz="0"/>'
                '</inertial>')
    p = params
    m = DEFAULT_MAPPING
    return "\n".join([
        '<?xml version="1.0"?>', f'<robot name="{name}">',
        f'<link name="{m["hub"]}">{inertial(p.hub_mass, (0.0, 0.0, -p.hub_offset), p.hub_inertia)}</link>',
        f'<link name="{m["pendulum"]}">{inertial(p.pendulum_mass, (0.0, 0.0, -p.pendulum_offset), p.pendulum_inertia)}'
        '</link>',
        f'<link name="{m["shell"]}">{inertial(p.shell_mass, p.shell_com_offset, p.shell_inertia)}</link>',
        f'<link name="{m["contact"]}"><collision><geometry><sphere radius="{p.shell_radius!r}"/></geometry>'
        '</collision></link>',
        f'<joint name="{m["steer"]}" type="revolute"><origin xyz="0 0 0" rpy="0 0 0"/><parent link="{m["hub"]}"/>'
        f'<child link="{m["pendulum"]}"/><axis xyz="1 0 0"/><limit lower="{p.tilt_lower!r}" upper="{p.tilt_upper!r}"/>'
        f'<dynamics damping="{p.tilt_damping!r}" friction="{p.tilt_coulomb!r}"/></joint>',
        f'<joint name="{m["drive"]}" type="continuous"><origin xyz="0 0 0" rpy="0 0 0"/><parent link="{m["hub"]}"/>'
        f'<child link="{m["shell"]}"/><axis xyz="0 -1 0"/>'
        f'<dynamics damping="{p.drive_damping!r}" friction="{p.drive_coulomb!r}"/></joint>',
        f'<joint name="beadlocked" type="fixed"><parent link="{m["shell"]}"/><child link="{m["contact"]}"/></joint>',
        "</robot>", ""])
