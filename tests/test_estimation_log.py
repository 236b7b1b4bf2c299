"""The output-feedback loop's bookkeeping, bit for bit: the log's records computed when read against the
per-update formulas, and the loop's fused chart conversions against the generic chain."""

import math

import numpy as np

from spherectl.estimation.loop import EstimationLog, wrap_errors

NAMES = ["heading", "lean", "spin", "pendulum_pitch", "tilt", "lean_rate", "axle_rate", "normal_rate",
         "pendulum_pitch_rate", "tilt_rate", "gyro_bias_x", "gyro_bias_y", "gyro_bias_z", "drive_quantisation",
         "tilt_quantisation"]
MARGINAL = list(range(13))  # the NEES leaves the quantisation states out


def _bits(a) -> bytes:
    return np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes()


def _records(rng, k):
    """*k* updates: estimates, truths (angle errors of many turns, some exact multiples of pi), covariances
    (positive definite, widely scaled), NIS."""
    n = len(NAMES)
    z = rng.standard_normal((k, n)) * np.exp(2 * rng.standard_normal(n))
    truth = z - rng.standard_normal((k, n)) * 1e-2
    truth[:, :5] += 2 * math.pi * rng.integers(-3, 4, (k, 5))
    truth[: k // 4, 0] = z[: k // 4, 0] - math.pi * rng.integers(-4, 5, k // 4)  # errors of exactly m pi
    a = rng.standard_normal((k, n, n)) * np.exp(rng.standard_normal(n))
    P = a @ a.transpose(0, 2, 1) + 1e-6 * np.eye(n)
    return z, truth, P, rng.chisquare(8, k)


def _per_update(z, truth, P, m):
    """What the loop recorded at each update before the log computed its records when read."""
    e = wrap_errors(z - truth, NAMES)
    return (z - e, np.sqrt(np.maximum(np.diag(P), 0.0)),
            float(e[m] @ np.linalg.solve(P[np.ix_(m, m)], e[m])))


def test_the_log_read_at_once_has_the_bits_of_the_per_update_records():
    rng = np.random.default_rng(19)
    z, truth, P, nis = _records(rng, 600)
    log = EstimationLog(NAMES, MARGINAL)
    for k in range(len(z)):
        log.append(0.005 * k, z[k].copy(), truth[k].copy(), P[k].copy(), nis[k])
    a = log.arrays()
    ref = [_per_update(z[k], truth[k], P[k], MARGINAL) for k in range(len(z))]
    assert _bits(a["estimate"]) == _bits(z)
    assert _bits(a["truth"]) == _bits([r[0] for r in ref])
    assert _bits(a["error"]) == _bits([z[k] - r[0] for k, r in enumerate(ref)])
    assert _bits(a["sigma"]) == _bits([r[1] for r in ref])
    assert _bits(a["nees"]) == _bits([r[2] for r in ref])  # a summed-in-another-order dot (einsum) differs here
    assert _bits(a["nis"]) == _bits(nis)
    assert _bits(a["t"]) == _bits(0.005 * np.arange(len(z)))
    # the errors are the wrapped ones, the multiples of pi among them included (estimate minus the reported truth:
    # to the rounding of the estimate's size)
    assert np.all(np.abs(a["error"][:, :5]) <= math.pi + 1e-15 * (1.0 + np.abs(z[:, :5]) + np.abs(truth[:, :5])))
    assert np.any(np.abs(z[:, 0] - truth[:, 0]) > 3 * math.pi)


def test_the_log_of_a_constant_gain_filter_has_no_sigma_nees_or_nis_and_reads_again_after_more_updates():
    rng = np.random.default_rng(7)
    z, truth, P, nis = _records(rng, 20)
    log = EstimationLog(NAMES, MARGINAL)
    for k in range(10):
        log.append(0.01 * k, z[k].copy(), truth[k].copy(), None, nis[k])
    first = log.arrays()
    assert np.all(np.isnan(first["sigma"])) and np.all(np.isnan(first["nees"])) and np.all(np.isnan(first["nis"]))
    first["error"][:] = 0.0  # the caller's copy: the log's records stay
    for k in range(10, 20):
        log.append(0.01 * k, z[k].copy(), truth[k].copy(), P[k].copy(), nis[k])
    a = log.arrays()
    assert len(log) == 20 and a["nees"].shape == (20,)
    assert np.all(np.isnan(a["nees"][:10])) and np.all(np.isfinite(a["nees"][10:]))
    assert _bits(a["nees"][10:]) == _bits([_per_update(z[k], truth[k], P[k], MARGINAL)[2] for k in range(10, 20)])
    assert _bits(a["error"][:10]) != _bits(np.zeros((10, len(NAMES))))
    assert log.t == list(0.01 * np.arange(20)) and log.nees[10] == a["nees"][10]


def test_an_empty_log_reads_as_empty_arrays():
    a = EstimationLog(NAMES, MARGINAL).arrays()
    assert all(v.size == 0 for v in a.values())
