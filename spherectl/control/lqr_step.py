"""The gain-scheduled LQR's step as one CasADi expression, evaluated in place on numpy buffers (issue 19).

:class:`~spherectl.control.scheduled_lqr.ScheduledLqr` computes its law -- measure the attitude and the
axle-frame rates, form the deviation from the trim, interpolate the gain at the measured speed,
saturate -- in Python floats: about 150 interpreted operations, ~25-40 us a call on the loaded
project machine. Here the same arithmetic, in the same order, is one SX :class:`casadi.Function`
evaluated through its *function buffer*: the input and output are numpy arrays bound once
(``FunctionBuffer.set_arg`` / ``set_res``), so a call is a copy of the state into the input, one
evaluation of the expression graph (well under a microsecond) and the reading of eight numbers. What
needs Python's control flow stays in Python: the reference, the held heading, the trim (cached per
reference), the integrator and its clamp rule (:meth:`ScheduledLqr.__call__`).

The gain's interval of the speed grid is an input too: the two neighbouring grid gains ``K_i``,
``K_(i+1)`` and speeds are written into the input when the interval changes (rarely: the speed moves
little in a sample) and the expression returns the measured speed, so that the caller checks the
interval and evaluates again in the rare step in which the speed left it. Interpolation, the
angle wrap (Python's floored ``%``) and the clamps are those of the Python law, so the torques
agree to rounding (``tests/test_scheduled_lqr_fast.py``: 1e-12 N m).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

__all__ = ["CompiledLqrLaw"]

_OUT = ("u0", "u1", "raw0", "raw1", "speed", "heading", "push0", "push1")
"""The outputs, in order: saturated and raw torques [N m], the measured forward speed [m/s] and
heading [rad], and ``-k[:, speed_error_integral]`` of the interpolated gain (the torque change per
metre of integrator)."""


_FUNCTIONS: dict = {}
"""The compiled laws by their constants (state size, indices, radius, limits), built once a process."""


def _wrap(a):
    """``wrap_angle`` of :mod:`~spherectl.control.scheduled_lqr` in SX: ``(a + pi) % (2 pi) - pi`` with
    Python's floored modulo (C's ``fmod``, moved into ``[0, 2 pi)``)."""
    two_pi = 2.0 * math.pi
    m = ca.fmod(a + math.pi, two_pi)
    return ca.if_else(m < 0, m + two_pi, m) - math.pi


class CompiledLqrLaw:
    """The law of one :class:`~spherectl.control.scheduled_lqr._FastTable` for a state of *n_state*
    entries (module docstring). Input layout: the state, then ``x0`` (8), ``u0`` (2), the heading
    reference, the integrator, the interval's two speeds and the two gains (2 x 10 each)."""

    def __init__(self, fast, n_state: int):
        self.fast = fast
        self.n_state = n_state
        self._p = n_state  # where the parameters start
        self._interval = n_state + 12  # speed_i, speed_(i+1), K_i, K_(i+1)
        size = self._interval + 2 + 40
        key = (n_state, fast.idx, fast.radius, fast.heading_limit, fast.v_lo, fast.v_hi, fast.limits)
        self.function = _FUNCTIONS.get(key)
        if self.function is None:  # the expression's constants: kept per table, one buffer per controller
            z = ca.SX.sym("z", size)
            self.function = _FUNCTIONS[key] = ca.Function("lqr_step", [z], [self._expression(z)], {"cse": True})
        self.input = np.zeros(size)
        self.output = np.zeros(len(_OUT))
        self._buffer, self._eval = self.function.buffer()
        self._buffer.set_arg(0, memoryview(self.input))
        self._buffer.set_res(0, memoryview(self.output))
        self.gains = [np.concatenate([fast.k[i][0], fast.k[i][1], fast.k[i + 1][0], fast.k[i + 1][1]])
                      for i in range(fast.last + 1)]
        self.index = -1
        self.bounds = (math.inf, -math.inf)

    def __getstate__(self) -> dict:
        """Pickled as the table and the input's contents (a process pool's worker builds the
        expression again: CasADi's buffers are not picklable)."""
        return {"fast": self.fast, "n_state": self.n_state, "input": self.input.copy(), "index": self.index}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["fast"], state["n_state"])
        self.input[:] = state["input"]
        if state["index"] >= 0:
            self.set_interval(state["index"])

    def _expression(self, z):
        f = self.fast
        q, d, tl, o, dr, tr = f.idx
        p = self._p
        x0 = [z[p + j] for j in range(8)]
        u0a, u0b, heading_ref, integral = z[p + 8], z[p + 9], z[p + 10], z[p + 11]
        s_lo, s_hi = z[self._interval], z[self._interval + 1]
        ka = [[z[self._interval + 2 + 10 * r + c] for c in range(10)] for r in range(2)]
        kb = [[z[self._interval + 22 + 10 * r + c] for c in range(10)] for r in range(2)]
        # _measure_scalars, operation for operation
        qw, qx, qy, qz = z[q], z[q + 1], z[q + 2], z[q + 3]
        norm = ca.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        w, x, y, zq = qw / norm, qx / norm, qy / norm, qz / norm
        r00, r01, r02 = w * w + x * x - y * y - zq * zq, 2 * (x * y - w * zq), 2 * (x * zq + w * y)
        r10, r11, r12 = 2 * (x * y + w * zq), w * w - x * x + y * y - zq * zq, 2 * (y * zq - w * x)
        r20, r21, r22 = 2 * (x * zq - w * y), 2 * (y * zq + w * x), w * w - x * x - y * y + zq * zq
        lean = ca.asin(ca.fmin(ca.fmax(r21, -1.0), 1.0))
        heading = ca.atan2(-r01, r11)
        spin = ca.atan2(-r20, r22)
        ox, oy, oz = z[o], z[o + 1], z[o + 2]
        a0 = r00 * ox + r01 * oy + r02 * oz
        a1 = r10 * ox + r11 * oy + r12 * oz
        a2 = r20 * ox + r21 * oy + r22 * oz
        ch, sh, cl, sl = ca.cos(heading), ca.sin(heading), ca.cos(lean), ca.sin(lean)
        b0 = ch * a0 + sh * a1
        b1 = -sh * a0 + ch * a1
        w0, w1, w2 = b0, cl * b1 + sl * a2, -sl * b1 + cl * a2
        spin_rate = w1 - w2 * ca.tan(lean)
        pitch = _wrap(spin + z[d])
        speed = f.radius * (w1 * cl - w2 * sl)
        lim = f.heading_limit
        heading_error = ca.fmin(ca.fmax(_wrap(heading - heading_ref), -lim), lim)
        dev = [lean - x0[0], _wrap(pitch - x0[1]), z[tl] - x0[2], w0 - x0[3], w1 - x0[4], w2 - x0[5],
               spin_rate + z[dr] - x0[6], z[tr] - x0[7], heading_error, integral]
        v = ca.fmin(ca.fmax(speed, f.v_lo), f.v_hi)
        s = (v - s_lo) / (s_hi - s_lo)
        r_ = 1.0 - s

        def dot(row):  # sum(map(mul, row, dev)): from the left, as Python's sum of floats
            acc = 0.0
            for kj, dj in zip(row, dev):
                acc = acc + kj * dj
            return acc

        raw0 = u0a - (r_ * dot(ka[0]) + s * dot(kb[0]))
        raw1 = u0b - (r_ * dot(ka[1]) + s * dot(kb[1]))
        l0, l1 = f.limits
        u_0 = ca.fmin(ca.fmax(raw0, -l0), l0)
        u_1 = ca.fmin(ca.fmax(raw1, -l1), l1)
        push0 = -(r_ * ka[0][9] + s * kb[0][9])
        push1 = -(r_ * ka[1][9] + s * kb[1][9])
        return ca.vertcat(u_0, u_1, raw0, raw1, speed, heading, push0, push1)

    def set_interval(self, i: int) -> None:
        """Write grid interval *i*'s speeds and gains into the input."""
        sp = self.fast.speeds
        a = self._interval
        self.input[a] = sp[i]
        self.input[a + 1] = sp[i + 1]
        self.input[a + 2:a + 42] = self.gains[i]
        self.index = i
        # the speeds (clamped to the grid) for which bisect picks interval i
        self.bounds = (-math.inf if i == 0 else sp[i], math.inf if i == self.fast.last else sp[i + 1])

    def set_trim(self, x0: list, u0a: float, u0b: float) -> None:
        """Write the trim (``ScheduleTable.trim`` at the reference) into the input."""
        p = self._p
        self.input[p:p + 8] = x0
        self.input[p + 8] = u0a
        self.input[p + 9] = u0b

    def __call__(self, x, heading_ref: float, integral: float) -> list:
        """The outputs (:data:`_OUT`) for state *x*, evaluated in the gain interval of the speed they
        measure."""
        inp = self.input
        inp[:self.n_state] = x
        p = self._p
        inp[p + 10] = heading_ref
        inp[p + 11] = integral
        self._eval()
        out = self.output.tolist()
        lo, hi = self.bounds
        v = out[4]
        if not (lo <= v < hi):  # the speed left the interval: its own interval, evaluated again
            i, _ = self.fast.weights(v)
            self.set_interval(i)
            self._eval()
            out = self.output.tolist()
        return out
