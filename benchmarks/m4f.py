"""The Cortex-M4F step-time ESTIMATE shared by the export benchmarks: cycles per arithmetic operation
(:data:`M4F_CYCLES`), the clock (:data:`M4F_CLOCK_HZ`), and the operation count of a CasADi SX Function
(:func:`sx_operation_counts`).

The cycle costs come from the Cortex-M4 Technical Reference Manual's FPU timings (ARM DDI 0439B,
table 7-1: VADD/VSUB/VMUL 1 cycle, VMLA 3, VDIV/VSQRT 14, VLDR 2), each operation counted *with its
operand loads, store and loop overhead*, as the compiled inner loops show them. Double precision has no
FPU on the M4F (software floating point): its costs are those of libgcc's soft-float routines, rougher
still. Every figure made from them is an estimate, and says so.

``bench_export.py`` counts the hand-written LQR/MPC step by running it compiled as C++ with a counting
number type (``export_opcount.hpp``). The EKF's step is CasADi's generated code of the filter Functions
(:func:`spherectl.estimation.filters.ekf_functions`); its operations are counted statically instead, on
the very SX graphs that are generated (the exact transition Jacobian's MX prediction expanded to SX
for the count): every instruction of the straight-line code is one operation, so the count per call is exact for that graph (no branches; the manoeuvre
detection's rare second update and the array copies around the calls are not counted).
"""

from __future__ import annotations

import casadi as ca

__all__ = ["M4F_CYCLES", "M4F_CLOCK_HZ", "OPERATION_CLASSES", "sx_operation_counts", "cycles"]

M4F_CYCLES = {
    # single precision on the FPU: an operation with its operand loads, stores and loop overhead, as in
    # the compiled inner loops (a multiply-add of a dot product: 2 VLDR 4 cycles + VMLA 3 + pointer
    # increments and branch ~3 = ~10 cycles, counted as one mul and one add: 5 each)
    "single": {"add": 5.0, "mul": 5.0, "div": 18.0, "sqrt": 18.0, "cmp": 4.0, "libm": 150.0},
    # double precision, software floating point (libgcc's __aeabi_dadd/dmul/ddiv, newlib's sqrt and
    # trigonometry): call, unpack, operate, round, pack
    "double": {"add": 60.0, "mul": 55.0, "div": 130.0, "sqrt": 400.0, "cmp": 25.0, "libm": 2500.0},
}
"""Cycles per counted operation on a Cortex-M4F (module docstring; an estimate)."""
M4F_CLOCK_HZ = 168e6
OPERATION_CLASSES: tuple[str, ...] = ("add", "mul", "div", "sqrt", "cmp", "libm")

_CLASS_OF = {
    ca.OP_ADD: "add", ca.OP_SUB: "add", ca.OP_NEG: "add", ca.OP_TWICE: "add", ca.OP_FABS: "add",
    ca.OP_MUL: "mul", ca.OP_SQ: "mul", ca.OP_IF_ELSE_ZERO: "mul",
    ca.OP_DIV: "div", ca.OP_INV: "div",
    ca.OP_SQRT: "sqrt",
    ca.OP_LT: "cmp", ca.OP_LE: "cmp", ca.OP_EQ: "cmp", ca.OP_NE: "cmp", ca.OP_NOT: "cmp", ca.OP_AND: "cmp",
    ca.OP_OR: "cmp", ca.OP_FMIN: "cmp", ca.OP_FMAX: "cmp", ca.OP_SIGN: "cmp", ca.OP_COPYSIGN: "cmp",
    ca.OP_FLOOR: "cmp", ca.OP_CEIL: "cmp",
}
# not arithmetic: inputs, outputs, constants and copies (their loads are in the cycle costs above)
_FREE = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_ASSIGN, ca.OP_PARAMETER}


def sx_operation_counts(fn: ca.Function) -> dict[str, int]:
    """Operations of one call of the SX Function *fn* by class (:data:`OPERATION_CLASSES`); every
    other operation (sin, cos, tan, asin, atan2, exp, log, pow, fmod, ...) counts as ``libm``."""
    if not fn.is_a("SXFunction"):
        fn = fn.expand()
    counts = dict.fromkeys(OPERATION_CLASSES, 0)
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        if op in _FREE:
            continue
        counts[_CLASS_OF.get(op, "libm")] += 1
    return counts


def cycles(counts: dict[str, float], precision: str) -> float:
    """Estimated Cortex-M4F cycles of *counts* in *precision* (``"single"`` or ``"double"``)."""
    return float(sum(M4F_CYCLES[precision][k] * counts.get(k, 0) for k in OPERATION_CLASSES))
