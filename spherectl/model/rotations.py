"""Rotation matrices, quaternions and Euler angles, in CasADi (symbolic) and numpy (numeric).

Conventions, fixed once for the whole package:

- A rotation matrix ``R`` maps components in a body frame to components in the world frame:
  ``v_world = R @ v_body``.
- ``rot_x(a)``, ``rot_y(a)``, ``rot_z(a)`` are right-handed rotations by ``a`` [rad] about the
  named axis (thesis eqs. 4.3-4.6).
- Quaternions are Hamilton unit quaternions, scalar first ``(w, x, y, z)``; ``quat_to_matrix``
  returns the matrix of the *normalised* quaternion, so a slightly denormalised state still
  describes a proper rotation.
- ``vee`` inverts ``skew``: ``skew(w) @ v == cross(w, v)``.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

__all__ = [
    "rot_x",
    "rot_y",
    "rot_z",
    "skew",
    "vee",
    "quat_to_matrix",
    "quat_multiply",
    "np_rot_x",
    "np_rot_y",
    "np_rot_z",
    "np_quat_to_matrix",
    "np_matrix_to_quat",
    "np_euler_zyx",
    "np_euler_zxy",
]


def rot_x(a):
    """Symbolic rotation by *a* about x."""
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))


def rot_y(a):
    """Symbolic rotation by *a* about y."""
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))


def rot_z(a):
    """Symbolic rotation by *a* about z."""
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def skew(w):
    """Symbolic cross-product matrix of a 3-vector."""
    return ca.vertcat(
        ca.horzcat(0, -w[2], w[1]), ca.horzcat(w[2], 0, -w[0]), ca.horzcat(-w[1], w[0], 0)
    )


def vee(m):
    """The 3-vector of a skew matrix (the antisymmetric part is used, so round-off cancels)."""
    return 0.5 * ca.vertcat(m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1])


def quat_to_matrix(q):
    """Rotation matrix of the quaternion ``q = (w, x, y, z)``, normalised inside."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    n = w * w + x * x + y * y + z * z
    return ca.vertcat(
        ca.horzcat(w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z),
    ) / n


def quat_multiply(p, q):
    """Hamilton product ``p * q`` of two symbolic quaternions."""
    pw, pv = p[0], p[1:4]
    qw, qv = q[0], q[1:4]
    return ca.vertcat(pw * qw - ca.dot(pv, qv), pw * qv + qw * pv + ca.cross(pv, qv))


# ---------------------------------------------------------------------- numpy
def np_rot_x(a: float) -> np.ndarray:
    """Numeric rotation by *a* about x."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def np_rot_y(a: float) -> np.ndarray:
    """Numeric rotation by *a* about y."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def np_rot_z(a: float) -> np.ndarray:
    """Numeric rotation by *a* about z."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def np_quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix of the (normalised) quaternion ``q = (w, x, y, z)``."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
        ]
    )


def np_matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (w >= 0) of a rotation matrix (Shepperd's method, stable everywhere).

    Computed on Python floats with the numpy route's operations in its order (the trace summed left to
    right as ``numpy.trace`` does, the first largest candidate as ``numpy.argmax`` picks it, IEEE square
    roots and quotients): the same bits, several times faster; a matrix with a non-finite trace, or one far
    from a rotation (a negative square root), takes the numpy route (:func:`_np_matrix_to_quat`)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = np.asarray(r, dtype=float).tolist()
    tr = r00 + r11 + r22
    if not math.isfinite(tr):
        return _np_matrix_to_quat(r)
    try:
        i, best = 0, tr
        for j, c in ((1, r00), (2, r11), (3, r22)):
            if c > best:
                i, best = j, c
        if i == 0:
            w = 0.5 * math.sqrt(1.0 + tr)
            q = [w, (r21 - r12) / (4 * w), (r02 - r20) / (4 * w), (r10 - r01) / (4 * w)]
        elif i == 1:
            x = 0.5 * math.sqrt(1.0 + 2 * r00 - tr)
            q = [(r21 - r12) / (4 * x), x, (r01 + r10) / (4 * x), (r02 + r20) / (4 * x)]
        elif i == 2:
            y = 0.5 * math.sqrt(1.0 + 2 * r11 - tr)
            q = [(r02 - r20) / (4 * y), (r01 + r10) / (4 * y), y, (r12 + r21) / (4 * y)]
        else:
            z = 0.5 * math.sqrt(1.0 + 2 * r22 - tr)
            q = [(r10 - r01) / (4 * z), (r02 + r20) / (4 * z), (r12 + r21) / (4 * z), z]
    except (ValueError, ZeroDivisionError):  # a negative square root or a zero one: far from a rotation
        return _np_matrix_to_quat(r)
    return np.array(q if q[0] >= 0 else [-v for v in q])


def _np_matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """:func:`np_matrix_to_quat` on numpy scalars (the reference route; any input)."""
    r = np.asarray(r, dtype=float)
    tr = np.trace(r)
    cands = np.array([tr, r[0, 0], r[1, 1], r[2, 2]])
    i = int(np.argmax(cands))
    if i == 0:
        w = 0.5 * np.sqrt(1.0 + tr)
        q = [w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w)]
    elif i == 1:
        x = 0.5 * np.sqrt(1.0 + 2 * r[0, 0] - tr)
        q = [(r[2, 1] - r[1, 2]) / (4 * x), x, (r[0, 1] + r[1, 0]) / (4 * x), (r[0, 2] + r[2, 0]) / (4 * x)]
    elif i == 2:
        y = 0.5 * np.sqrt(1.0 + 2 * r[1, 1] - tr)
        q = [(r[0, 2] - r[2, 0]) / (4 * y), (r[0, 1] + r[1, 0]) / (4 * y), y, (r[1, 2] + r[2, 1]) / (4 * y)]
    else:
        z = 0.5 * np.sqrt(1.0 + 2 * r[2, 2] - tr)
        q = [(r[1, 0] - r[0, 1]) / (4 * z), (r[0, 2] + r[2, 0]) / (4 * z), (r[1, 2] + r[2, 1]) / (4 * z), z]
    q = np.array(q)
    return q if q[0] >= 0 else -q


def np_euler_zyx(r: np.ndarray) -> tuple[float, float, float]:
    """``(psi, theta, phi)`` with ``r = Rz(psi) Ry(theta) Rx(phi)`` (thesis convention)."""
    psi = np.arctan2(r[1, 0], r[0, 0])
    theta = np.arcsin(np.clip(-r[2, 0], -1.0, 1.0))
    phi = np.arctan2(r[2, 1], r[2, 2])
    return float(psi), float(theta), float(phi)


def np_euler_zxy(r: np.ndarray) -> tuple[float, float, float]:
    """``(psi, phi, theta)`` with ``r = Rz(psi) Rx(phi) Ry(theta)`` (analysis chart)."""
    phi = np.arcsin(np.clip(r[2, 1], -1.0, 1.0))
    psi = np.arctan2(-r[0, 1], r[1, 1])
    theta = np.arctan2(-r[2, 0], r[2, 2])
    return float(psi), float(phi), float(theta)
