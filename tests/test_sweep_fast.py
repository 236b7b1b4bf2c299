"""The sweep at its compiled bound (issue 19): buffered batch evaluation and vectorised mode tracking.

* :class:`~spherectl.stability.batched.BatchModel` evaluates the mapped compiled Functions on numpy
  buffers bound to their arguments and results; every row must be what one call of the unmapped
  Function gives at that point (exact: the same compiled code), in every tilt mode (no, one and two
  joint constants), in one chunk and across chunks, and a later call must not change an earlier
  result.
* :func:`~spherectl.stability.modes.track_modes` assigns all steps at once and iterates to a fixed
  point; it must reorder exactly as the step-by-step recursion does, including the sweeps where two
  real eigenvalues meet as a complex pair (both equally far from the conjugates: a tie).
"""

from __future__ import annotations

import numpy as np
import pytest

import spherectl as sc
from spherectl.model.params import PARAM_NAMES
from spherectl.stability import batched, modes
from spherectl.stability.rolling_batch import reduced_jacobians, straight_rolling_batch


@pytest.mark.parametrize("tilt", ["passive", "locked", "servo"])
def test_buffered_batch_rows_equal_single_calls(tilt, monkeypatch):
    bm = batched.batch_model(tilt)
    rng = np.random.default_rng(1)
    n = 23
    x = rng.normal(scale=0.2, size=(n, bm.nx))
    u = rng.normal(size=(n, bm.nu))
    p = sc.preset().to_vector()
    c = rng.uniform(1.0, 3.0, size=bm.nc)
    xdot = bm.xdot(x, u, p, c)
    a, b = bm.jacobian(x, u, p, c)
    for k in (0, 7, n - 1):
        ra, rb = bm._jac(x[k], u[k], p, c)
        np.testing.assert_array_equal(a[k], np.asarray(ra))
        np.testing.assert_array_equal(b[k], np.asarray(rb))
        np.testing.assert_array_equal(xdot[k], np.asarray(bm._dyn(x[k], u[k], p, c)).ravel())
    assert np.max(np.abs(a)) > 0.1  # not the zeros of an unbound buffer
    keep = a.copy()
    bm.jacobian(x[::-1], u[::-1], p, c)  # the same size again: the returned arrays are the caller's
    np.testing.assert_array_equal(a, keep)
    va, _ = bm.jacobian_views(x, u, p, c)
    np.testing.assert_array_equal(va, a)
    monkeypatch.setattr(batched, "_CHUNK", 5)  # across chunks of 5, 5, 5, 5, 3
    np.testing.assert_array_equal(bm.jacobian(x, u, p, c)[0], a)
    np.testing.assert_array_equal(bm.xdot(x, u, p, c), xdot)


def _sweep_eigen(tilt, speeds, kp=None, kd=None, preset="thesis"):
    n = speeds.size
    pv = np.broadcast_to(sc.preset(preset).to_vector(), (n, len(PARAM_NAMES)))
    x, u, c, _ = straight_rolling_batch(pv, speeds, tilt, kp, kd)
    return np.linalg.eig(reduced_jacobians(x, u, c, pv, tilt))


@pytest.mark.parametrize("tilt, lo, hi, n, gains", [("passive", 0.0, 10.0, 400, (None, None)),
                                                     ("locked", 0.0, 10.0, 400, (None, None)),
                                                     ("servo", 0.0, 8.0, 150, (5.0, 0.5)),
                                                     ("passive", 0.0, 3.0, 97, (None, None)),
                                                     ("locked", 0.0, 1.0, 3, (None, None))])
def test_vectorised_tracking_equals_the_recursion(tilt, lo, hi, n, gains):
    values, vectors = _sweep_eigen(tilt, np.linspace(lo, hi, n), *gains)
    fast = modes._track_vectorised(values, vectors)
    slow = modes._track_sequential(values, vectors)
    assert fast is not None
    np.testing.assert_array_equal(fast[0], slow[0])
    np.testing.assert_array_equal(fast[1], slow[1])
    got = modes.track_modes(values, vectors)
    np.testing.assert_array_equal(got[0], slow[0])


def test_a_real_pair_meeting_as_a_complex_pair_is_tracked_as_the_recursion_does():
    """The passive sweep from rest: two real eigenvalues become a conjugate pair at its second step
    (a tie of the cheapest choices, decided by linear_sum_assignment as in the recursion)."""
    values, vectors = _sweep_eigen("passive", np.linspace(0.0, 10.0, 1000))
    n = values.shape[1]
    pred = np.concatenate([values[:1], values[1:-1]])
    overlap = 0.5 * (1 - np.clip(np.abs(np.matmul(vectors[:-1].conj().transpose(0, 2, 1), vectors[1:])), 0, 1))
    cost = np.abs(pred[:, :, None] - values[1:, None, :]) / (1 + np.abs(pred))[:, :, None] + overlap
    first = np.argmin(cost, axis=2)
    assert np.any(~np.all(np.sort(first, axis=1) == np.arange(n), axis=1))  # the collision is there
    fast, slow = modes._track_vectorised(values, vectors), modes._track_sequential(values, vectors)
    np.testing.assert_array_equal(fast[0], slow[0])


def test_scan_composes_the_permutations():
    rng = np.random.default_rng(4)
    mu = np.array([rng.permutation(5) for _ in range(37)])
    first = rng.permutation(5)
    perm = [first]
    for row in mu:
        perm.append(row[perm[-1]])
    np.testing.assert_array_equal(modes._scan(mu, first), np.array(perm))
