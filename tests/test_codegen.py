"""Compiled C code and the buffer-based evaluator agree with CasADi's virtual machine."""

from __future__ import annotations

import numpy as np
import pytest

import spherectl as sc
from spherectl.model.codegen import CompilerNotFoundError, Evaluator, compile_model

from .conftest import random_physical_state


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("spherectl-cache")


def test_compiled_matches_virtual_machine(cache):
    model = sc.build_model(sc.ModelSpec(chart="analysis", tilt="servo"))
    params = sc.preset()
    c = [20.0, 1.0]
    fast = Evaluator(model, params, c, compiled=True, flags=("-O1",), cache_dir=cache)
    slow = Evaluator(model, params, c, compiled=False)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = model.from_physical(random_physical_state(rng), params)
        u = rng.normal(size=1)
        direct = np.asarray(model.dynamics(x, u, params.to_vector(), c)).ravel()
        np.testing.assert_allclose(fast.xdot(x, u), direct, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(slow.xdot(x, u), direct, rtol=1e-14, atol=1e-14)
        a_fast, b_fast = fast.jacobian(x, u)
        a_dm, b_dm = model.dynamics_jacobian(x, u, params.to_vector(), c)
        np.testing.assert_allclose(a_fast, np.asarray(a_dm), rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(b_fast, np.asarray(b_dm), rtol=1e-11, atol=1e-11)
        # and the exact Jacobian is the derivative: central differences
        h = 1e-6
        fd = np.column_stack([(slow.xdot(x + h * e, u) - slow.xdot(x - h * e, u)) / (2 * h) for e in np.eye(model.nx)])
        np.testing.assert_allclose(a_fast, fd, rtol=1e-6, atol=1e-6)


def test_library_is_cached(cache):
    model = sc.build_model(sc.ModelSpec(chart="analysis", tilt="servo"))
    first = compile_model(model, flags=("-O1",), cache_dir=cache)
    again = compile_model(model, flags=("-O1",), cache_dir=cache)
    assert again.library == first.library and not again.compiled_now


def test_no_compiler(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv("CC", raising=False)
    with pytest.raises(CompilerNotFoundError, match="no C compiler found: set the CC environment variable"):
        compile_model(sc.build_model(sc.ModelSpec(chart="analysis")), cache_dir=tmp_path)
