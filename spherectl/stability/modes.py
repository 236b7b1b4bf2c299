"""Eigenvalue modes along a sweep: tracked by continuity, labelled by what moves, paired, shaped.

Tracking
--------
Eigenvalues are followed along a sweep by continuity (an assignment that minimises the distance
to the linearly predicted eigenvalue plus the change of eigenvector direction), never by sort
order (:func:`track_modes`).

Labels
------
Each eigenvalue is labelled from its eigenvector's *rate content* (:func:`label_modes`): the
modulus of its components in ``pendulum_pitch_rate`` (pitch), ``axle_rate`` (speed),
``lean_rate`` (lean), ``normal_rate`` (heading) and ``tilt_rate`` (tilt), all in rad/s so they
compare:

* ``pitch wobble``: oscillatory, mostly pitch and speed (the fore-aft rocking of the pendulum
  and shell, thesis 3.3.1); ``speed``: real, mostly speed (the forward speed settling);
* ``lean/nutation``: oscillatory, mostly lean and heading: at rest the sideways rocking, at speed
  the nutation of the drive axis about the rolling direction (thesis 3.3.2);
  ``spin/heading``: real, mostly heading rate (the spin about the vertical decaying under the
  spin damping); ``lean`` when real and mostly lean;
* ``tilt wobble`` / ``tilt``: the pendulum swinging sideways on a free or servoed tilt joint;
* ``neutral``: ``|lambda|`` below :data:`NEUTRAL_TOL` (a family of steady motions, e.g. the speed
  without any damping); left out of the stability test.

Growth rate
-----------
The growth rate is the largest real part of the non-neutral eigenvalues (:func:`largest_growth`).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = ["NEUTRAL_TOL", "non_neutral_real", "largest_growth", "track_modes", "label_modes", "conjugate_tracks", "eigenvector_shape"]

NEUTRAL_TOL = 1e-8
"""[1/s] eigenvalues with a smaller modulus are neutral; the growth rate crossing this value is an onset."""

_GROUPS = {"pitch": "pendulum_pitch_rate", "speed": "axle_rate", "lean": "lean_rate",
           "heading": "normal_rate", "tilt": "tilt_rate"}


def non_neutral_real(values: np.ndarray) -> np.ndarray:
    """The real parts of *values* [1/s], ``-inf`` for the neutral ones (``|lambda| <=`` :data:`NEUTRAL_TOL`)."""
    return np.where(np.abs(values) > NEUTRAL_TOL, values.real, -np.inf)


def largest_growth(values: np.ndarray) -> np.ndarray:
    """The largest real part [1/s] of the non-neutral eigenvalues along the last axis of *values*
    (``-inf`` where all are neutral)."""
    return np.max(non_neutral_real(values), axis=-1)


def track_modes(values: np.ndarray, vectors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reorder eigenvalues ``(n_speeds, n)`` and eigenvector columns ``(n_speeds, n, n)`` along the
    sweep by continuity (module docstring)."""
    n_sp, n = values.shape
    vals = np.empty_like(values)
    vecs = np.empty_like(vectors)
    order0 = np.lexsort((values[0].imag, values[0].real))
    vals[0], vecs[0] = values[0, order0], vectors[0][:, order0]
    for k in range(1, n_sp):
        pred = 2 * vals[k - 1] - vals[k - 2] if k >= 2 else vals[k - 1]
        scale = 1.0 + np.abs(pred)
        cost = np.abs(pred[:, None] - values[k][None, :]) / scale[:, None]
        overlap = np.abs(vecs[k - 1].conj().T @ vectors[k])
        cost = cost + 0.5 * (1.0 - np.clip(overlap, 0, 1))
        _, cols = linear_sum_assignment(cost)
        vals[k], vecs[k] = values[k, cols], vectors[k][:, cols]
    return vals, vecs


def label_modes(values: np.ndarray, vectors: np.ndarray, names: list[str]) -> np.ndarray:
    """Label of each eigenvalue from its eigenvector's rate content (module docstring); *names*
    are the eigenvectors' state names."""
    groups = [g for g in _GROUPS if _GROUPS[g] in names]
    rows = [names.index(_GROUPS[g]) for g in groups]
    content = np.abs(vectors[..., rows, :]) ** 2  # (..., group, mode)
    total = content.sum(axis=-2, keepdims=True)
    share = content / np.where(total > 0, total, 1)
    weights = {g: share[..., i, :] for i, g in enumerate(groups)}
    zero = np.zeros(values.shape)
    longitudinal = weights["pitch"] + weights["speed"]
    lateral = weights["lean"] + weights["heading"]
    tilt = weights.get("tilt", zero)
    oscillatory = np.abs(values.imag) > 1e-9 * (1 + np.abs(values))
    out = np.empty(values.shape, dtype=object)
    lon = (longitudinal >= lateral) & (longitudinal >= tilt)
    lat = ~lon & (lateral >= tilt)
    til = ~lon & ~lat
    out[lon & oscillatory] = "pitch wobble"
    out[lon & ~oscillatory & (weights["speed"] >= weights["pitch"])] = "speed"
    out[lon & ~oscillatory & (weights["speed"] < weights["pitch"])] = "pitch"
    out[lat & oscillatory] = "lean/nutation"
    out[lat & ~oscillatory & (weights["heading"] >= weights["lean"])] = "spin/heading"
    out[lat & ~oscillatory & (weights["heading"] < weights["lean"])] = "lean"
    out[til & oscillatory] = "tilt wobble"
    out[til & ~oscillatory] = "tilt"
    out[np.abs(values) <= NEUTRAL_TOL] = "neutral"
    return out


def conjugate_tracks(values: np.ndarray) -> list[int | None]:
    """For each track of *values* ``(n_speeds, n)``, the track that is its complex conjugate along
    the sweep (or None)."""
    n = values.shape[1]
    out: list[int | None] = [None] * n
    for j in range(n):
        if np.all(np.abs(values[:, j].imag) < 1e-12):
            continue
        dist = [np.max(np.abs(values[:, i] - values[:, j].conj())) if i != j else np.inf for i in range(n)]
        i = int(np.argmin(dist))
        if dist[i] < 1e-6 * (1 + np.max(np.abs(values[:, j]))):
            out[j] = i
    return out


def eigenvector_shape(vector: np.ndarray, names: list[str]) -> dict:
    """*vector* in the named states, ``name -> [modulus, phase_deg]``, normalised to the largest
    modulus 1 with that component at phase 0."""
    k = int(np.argmax(np.abs(vector)))
    v = vector / vector[k]
    return {name: [float(abs(c)), float(np.degrees(np.angle(c)))] for name, c in zip(names, v)}
