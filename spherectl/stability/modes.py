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
    sweep by continuity (module docstring).

    Step ``k``'s assignment minimises ``|pred - lambda_k| / (1 + |pred|) + (1 - |v_(k-1)^H v_k|) / 2``
    over the permutations, ``pred`` extrapolated from the tracks at ``k - 1`` and ``k - 2``. Where each
    track's cheapest eigenvalue is a different one, that is the assignment; so all steps are first
    assigned at once (vectorised) from a guess of the tracks, the guess replaced by the result until
    it repeats -- then every step's assignment is the one the step-by-step recursion
    (:func:`_track_sequential`, with ``linear_sum_assignment``) makes, by induction over the steps.
    A sweep where some step has no such assignment, or no repetition within a few rounds, takes the
    recursion."""
    if values.shape[0] >= 3:
        tracked = _track_vectorised(values, vectors)
        if tracked is not None:
            return tracked
    return _track_sequential(values, vectors)


def _track_vectorised(values, vectors, rounds: int = 8):
    """:func:`track_modes` by the fixed point of the vectorised assignment, or None (its docstring).

    Worked in the eigen-solver's own order at each step: ``mu[k - 1, r]`` is the eigenvalue of step
    ``k`` that continues eigenvalue ``r`` of step ``k - 1``. Step ``k``'s cost needs only the
    predecessors at ``k - 2`` (``mu[k - 2]`` inverted), so a change of one step's assignment moves
    only the next step's cost: the rounds end after as many as there are changes in a row. The
    tracks are then the composition of the ``mu`` from the first step's sorted order. A step whose
    cheapest choices collide (a real pair meeting as a complex pair: both reals equally far from the
    two conjugates) is assigned as the recursion assigns it: its cost formed in the tracks' order and
    ``linear_sum_assignment`` (:func:`_step_cost`), so that ties break the same way."""
    n_sp, n = values.shape
    overlap = 0.5 * (1.0 - np.clip(np.abs(np.matmul(vectors[:-1].conj().transpose(0, 2, 1), vectors[1:])), 0, 1))
    rows = np.arange(n)
    pred = np.empty((n_sp - 1, n), dtype=values.dtype)
    pred[0] = values[0]
    pred[1:] = values[1:-1]  # first guess: no extrapolation
    perm = np.empty((n_sp, n), dtype=np.intp)
    perm[0] = np.lexsort((values[0].imag, values[0].real))
    mu = None
    collide = ()
    for _ in range(rounds):
        scale = 1.0 + np.abs(pred)
        cost = np.abs(pred[:, :, None] - values[1:, None, :]) / scale[:, :, None] + overlap
        new = np.argmin(cost, axis=2)
        collide = np.nonzero(~np.all(np.sort(new, axis=1) == rows, axis=1))[0]
        if len(collide) > max(8, n_sp // 20):
            return None  # many: the recursion is as quick
        if len(collide):
            perm = _compose(new, perm[0], values, vectors, set((collide + 1).tolist()))
        if mu is not None and np.array_equal(new, mu):
            break
        mu = new
        inv = np.argsort(mu, axis=1)  # the predecessor at k - 1 of each eigenvalue of step k
        pred[1:] = 2 * values[1:-1] - np.take_along_axis(values[:-2], inv[:-1], axis=1)
    else:
        return None
    if not len(collide):
        perm = _compose(mu, perm[0], values, vectors, set())
    return np.take_along_axis(values, perm, axis=1), np.take_along_axis(vectors, perm[:, None, :], axis=2)


def _compose(mu, first, values, vectors, collide: set) -> np.ndarray:
    """The tracks ``perm[k] = mu[k - 1][perm[k - 1]]`` from ``perm[0] = first`` (a prefix scan of the
    permutations by doubling); at the steps in *collide*, in order, ``mu[k - 1]`` is first made the
    recursion's assignment (in place, :func:`_step_cost`) and the scan made again from there."""
    for k in collide:  # a placeholder permutation: the scan then composes permutations only
        mu[k - 1] = np.arange(mu.shape[1])
    perm = _scan(mu, first)
    for k in sorted(collide):
        _, cols = linear_sum_assignment(_step_cost(values, vectors, perm[max(0, k - 2):k], k, shifted=k >= 2))
        mu[k - 1, perm[k - 1]] = cols
        # the later steps' raw orders continue the same eigenvalues: only which track holds which
        # changes, by the permutation sigma with perm[k][sigma] = cols
        sigma = np.argsort(perm[k])[cols]
        perm[k:] = perm[k:, sigma]
    return perm


def _scan(mu, first) -> np.ndarray:
    """``perm[0] = first``, ``perm[k] = mu[k - 1][perm[k - 1]]``: the compositions ``mu[k-1] o ... o
    mu[0]`` by doubling (Hillis and Steele), applied to *first*."""
    n = mu.shape[1]
    s = np.concatenate([np.arange(n)[None, :], mu])  # s[k]: raw order of step k-1 -> step k (s[0] = id)
    d = 1
    while d < len(s):
        s[d:] = np.take_along_axis(s[d:], s[:-d], axis=1)  # s[k] o s[k - d]
        d *= 2
    return s[:, first]


def _step_cost(values, vectors, last, k, *, shifted):
    """The assignment cost of step *k* as :func:`_track_sequential` forms it, the tracks of steps
    ``k - 2, k - 1`` given as the rows of *last* (only ``k - 1`` when not *shifted*)."""
    now = last[-1]
    prev = values[k - 1, now]
    pred = 2 * prev - values[k - 2, last[0]] if shifted else prev
    scale = 1.0 + np.abs(pred)
    cost = np.abs(pred[:, None] - values[k][None, :]) / scale[:, None]
    overlap = np.abs(vectors[k - 1][:, now].conj().T @ vectors[k])
    return cost + 0.5 * (1.0 - np.clip(overlap, 0, 1))


def _track_sequential(values: np.ndarray, vectors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`track_modes` step by step, each step's assignment by ``linear_sum_assignment``."""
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
