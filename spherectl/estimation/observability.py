"""Observability of the linearised discrete estimator model at the operating points of a design.

For the pair ``(F, H)`` of the discrete model (:mod:`spherectl.estimation.model`) the observable
subspace is the span of ``H', F' H', F'^2 H', ...``. Numerically the powers of ``F = I + A Ts +
...`` are nearly equal at a short sample time, so the test uses the same Krylov space of
``D = (F - I) / Ts`` (``span{H', D' H', ...}`` is the same space: ``F = I + Ts D``), orthonormalised
step by step (:func:`observable_subspace`): the rank is the dimension of that space and the
**unobservable directions** are an orthonormal basis of its complement, each named by the states it
moves (components above 0.1 of a unit vector). **Conditioning** is measured on the information
that a horizon of measurements carries (without process noise): ``W = sum_{k<N} (H F^k)' R^-1 (H
F^k)`` over ``N`` samples (1 s by default), restricted to the observable subspace. Its condition
number is ``sqrt(lambda_max / lambda_min)``, and ``1 / sqrt(lambda_min)`` is the smallest standard
deviation with which the **weakest** observable direction (named like the others) can be known from
that horizon: a large value means a direction observable only through small model couplings.

With the encoders' rounding errors as states (``quantisation="markov"``, 20 states) they are observable
only through the dynamics (each shares its encoder's row with the joint angle): on the thesis robot at
200 Hz, rank 17 of 20 at every moving speed of the grid (unobservable: ``x``, ``y``, ``heading``), and
at standstill, where both counts hold (``a = 1``), rank 15: also ``spin + drive_quantisation`` and
``lean + tilt + tilt_quantisation`` (a held count's error is then a constant that the spin's zero, or the
split of the pendulum's roll into lean and tilt, absorbs: known to a count).

What the directions mean for the controller (:data:`MEANING`): without a compass the heading is
unobservable (every sensor and the dynamics are invariant to a rotation about the vertical), so
the estimate dead-reckons and a heading reference holds only relative to the start, with an error
that grows with the integrated gyro noise; the position is never measured, and no controller here
uses it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model.params import RobotParams
from ..stability.steady import straight_rolling
from .config import SensorConfig
from .model import EstimatorModel, estimator_model

__all__ = ["ObservabilityRow", "observable_subspace", "observability", "observability_table", "MEANING"]

MEANING: dict[str, str] = {
    "x": "position: never measured; no controller here uses it",
    "y": "position: never measured; no controller here uses it",
    "heading": "heading: no compass; it dead-reckons, a heading reference holds relative to the start",
    "spin": "shell spin angle: the controllers use it only through the pendulum pitch",
    "drive_quantisation": "the drive encoder's rounding error: held at standstill, a constant that the spin's zero "
                          "absorbs (known to a count); moving, it is told apart through the dynamics",
    "tilt_quantisation": "the tilt encoder's rounding error: while the tilt holds a count at standstill, lean and tilt "
                         "are told apart only to that count (the accelerometer sees their sum)",
}


@dataclass(frozen=True)
class ObservabilityRow:
    """The observability of ``(F, H)`` at one operating point."""

    speed: float
    n_states: int
    rank: int
    condition: float
    unobservable: list[list[str]] = field(default_factory=list)
    weakest: list[str] = field(default_factory=list)
    weakest_sigma: float = float("nan")

    def to_dict(self) -> dict:
        """Plain dict."""
        return {"speed": self.speed, "n_states": self.n_states, "rank": self.rank,
                "condition": self.condition if np.isfinite(self.condition) else None,
                "unobservable": self.unobservable, "weakest": self.weakest,
                "weakest_sigma": self.weakest_sigma if np.isfinite(self.weakest_sigma) else None}


def observable_subspace(F, H, *, sample_time: float = 1.0, tol: float = 1e-9) -> np.ndarray:
    """Orthonormal basis (columns) of the observable subspace of ``(F, H)`` (module docstring);
    ``sample_time`` scales ``D = (F - I) / Ts``, *tol* is the relative size of a new direction below
    which it counts as already spanned."""
    F, H = np.asarray(F, dtype=float), np.atleast_2d(np.asarray(H, dtype=float))
    n = F.shape[0]
    D = (F - np.eye(n)) / sample_time
    basis = np.zeros((n, 0))
    vectors = H.T
    top = max(float(np.linalg.norm(H)), 1e-300)
    for _ in range(n):
        for v in vectors.T:
            w = v - basis @ (basis.T @ v)
            w = w - basis @ (basis.T @ w)
            norm = np.linalg.norm(w)
            if norm > tol * max(np.linalg.norm(v), top * tol):
                basis = np.column_stack([basis, w / norm])
        if basis.shape[1] == n:
            break
        vectors = D.T @ basis
        vectors = vectors / np.maximum(np.linalg.norm(vectors, axis=0), 1e-300)
    return basis


def observability(F, H, state_names, *, R=None, sample_time: float = 1.0, horizon: float = 1.0,
                  tol: float = 1e-9, speed: float = float("nan")) -> ObservabilityRow:
    """Rank, conditioning and the named unobservable and weakest directions of ``(F, H)`` (module
    docstring); *R* is the measurement covariance (identity when not given), *horizon* [s] the length
    of the information sum."""
    F, H = np.asarray(F, dtype=float), np.atleast_2d(np.asarray(H, dtype=float))
    basis = observable_subspace(F, H, sample_time=sample_time, tol=tol)
    n = len(state_names)
    r_inv = np.eye(H.shape[0]) if R is None else np.linalg.inv(np.asarray(R, dtype=float))
    info, hk = np.zeros((n, n)), H.copy()
    for _ in range(max(1, int(round(horizon / sample_time)))):
        info += hk.T @ r_inv @ hk
        hk = hk @ F
    lam, vec = np.linalg.eigh(basis.T @ info @ basis) if basis.size else (np.zeros(0), np.zeros((0, 0)))
    condition = float(np.sqrt(lam[-1] / lam[0])) if lam.size and lam[0] > 0 else float("inf")
    weakest_sigma = float(1.0 / np.sqrt(lam[0])) if lam.size and lam[0] > 0 else float("inf")
    weakest = []
    if lam.size:
        w = basis @ vec[:, 0]
        w = w / np.max(np.abs(w))
        weakest = [state_names[i] for i in np.flatnonzero(np.abs(w) > 0.1)]
    # complement: the null space of basis'
    if basis.shape[1] < n:
        _, _, vt = np.linalg.svd(basis.T if basis.size else np.zeros((1, n)))
        null = vt[basis.shape[1]:].T
    else:
        null = np.zeros((n, 0))
    directions = []
    for v in _rotate_to_states(null).T:
        v = v / np.max(np.abs(v))
        directions.append([state_names[i] for i in np.flatnonzero(np.abs(v) > 0.1)])
    return ObservabilityRow(float(speed), n, int(basis.shape[1]), condition, sorted(directions), weakest,
                            weakest_sigma)


def observability_table(params: RobotParams, sensors: SensorConfig, speeds, sample_time: float, *,
                        accel_bias: bool = True, position: bool = True,
                        quantisation: str = "white") -> list[ObservabilityRow]:
    """:func:`observability` of the estimator model at straight rolling at every speed of *speeds*
    [m/s] (a design's grid), with the position and the accelerometer biases in the state unless
    told otherwise; *quantisation* ``"markov"`` adds the encoders' rounding-error states (module docstring)."""
    model: EstimatorModel = estimator_model(sensors, float(sample_time), position=position, accel_bias=accel_bias,
                                            quantisation=quantisation)
    pv = params.to_vector()
    rows = []
    for v in speeds:
        op = straight_rolling(params, float(v))
        x, u, _ = op.vectors("torque")
        z = model.from_analysis(x)
        F = np.asarray(model.step_jacobian(z, u, pv)[0])
        H = np.asarray(model.measure_jacobian(z, u, pv))
        rows.append(observability(F, H, model.state_names, R=model.measurement_covariance(), sample_time=sample_time,
                                  speed=float(v)))
    return rows


def _rotate_to_states(null: np.ndarray) -> np.ndarray:
    """A basis of the same space whose vectors are as close to single states as possible (reduced
    row echelon form of the basis' transpose, pivots on the largest entries), so that a direction that
    is one state reads as that state alone."""
    if null.shape[1] == 0:
        return null
    m = null.T.copy()
    rows, cols = m.shape
    r = 0
    for c in range(cols):
        if r == rows:
            break
        pivot = r + int(np.argmax(np.abs(m[r:, c])))
        if abs(m[pivot, c]) < 1e-9:
            continue
        m[[r, pivot]] = m[[pivot, r]]
        m[r] /= m[r, c]
        for i in range(rows):
            if i != r:
                m[i] -= m[i, c] * m[r]
        r += 1
    return m.T
