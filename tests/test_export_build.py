"""Building an export: warning-free with the Makefile and CMake in both precisions, static memory and
libm only (the undefined symbols of the objects), no recursion and bounded stack (GCC's call graph),
the Cortex-M4F cross build and its size; the export folder's manifest and design.json."""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

import spherectl as sc
from spherectl.control import load_schedule
from spherectl.data import builtin_path
from spherectl.exceptions import ParameterError
from spherectl.export import (CORTEX_M4F_FLAGS, build_library, casadi_module, export_c, lqr_module, object_sizes,
                              write_library)
from spherectl.export.ccode import c_identifier, c_number
from spherectl.model.sphere import simulation_model

from .export_helpers import needs_toolchain

DESIGNS = ("lqr_cruise", "mpc_cruise")
LIBM = {"sin", "cos", "tan", "asin", "atan2", "fmod", "sqrt", "sinf", "cosf", "tanf", "asinf", "atan2f", "fmodf",
        "sqrtf", "fabs", "fabsf", "sincos", "sincosf"}  # sincos: GCC joins a sin and a cos of one angle
COMPILER_SUPPORT = {"memcpy", "memmove", "memset"}  # what GCC may emit for a copy loop, in any C environment


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    root = tmp_path_factory.mktemp("exports")
    return {d: export_c(builtin_path("controllers", d), sc.preset(), root / d) for d in DESIGNS}


@needs_toolchain
@pytest.mark.parametrize("precision", ["double", "single"])
@pytest.mark.parametrize("design", DESIGNS)
def test_make_builds_warning_free_with_werror(exports, design, precision):
    folder = exports[design].folder
    out = subprocess.run(["make", "-C", str(folder), f"PRECISION={precision}", f"BUILD=build-{precision}"],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "warning" not in (out.stdout + out.stderr).lower()
    compile_lines = [line for line in out.stdout.splitlines() if " -c src/" in line]
    assert compile_lines and all("-std=c99 -Wall -Wextra -Werror" in line for line in compile_lines)
    assert (folder / f"build-{precision}" / f"lib{exports[design].prefix}.a").is_file()


@needs_toolchain
def test_a_warning_breaks_the_build(exports, tmp_path):
    """-Werror is in force: an unused variable in a copy of a source stops make."""
    folder = tmp_path / "broken"
    shutil.copytree(exports["lqr_cruise"].folder, folder, ignore=shutil.ignore_patterns("build*"))
    src = folder / "src" / "lqr_cruise.c"
    src.write_text(src.read_text().replace("int c, saturated[", "int unused_here = 0, c, saturated[", 1))
    out = subprocess.run(["make", "-C", str(folder)], capture_output=True, text=True)
    assert out.returncode != 0 and "unused_here" in out.stderr


@pytest.mark.skipif(not shutil.which("cmake") or not shutil.which("cc"), reason="no cmake or C compiler")
@pytest.mark.parametrize("design", DESIGNS)
def test_cmake_builds_it_too(exports, design, tmp_path):
    folder = exports[design].folder
    build = tmp_path / "cmake"
    for cmd in (["cmake", "-S", str(folder), "-B", str(build), f"-D{design.upper()}_SINGLE_PRECISION=ON"],
                ["cmake", "--build", str(build)]):
        out = subprocess.run(cmd, capture_output=True, text=True)
        assert out.returncode == 0, out.stdout + out.stderr
    assert (build / f"lib{design}.a").is_file()


@needs_toolchain
@pytest.mark.parametrize("design", DESIGNS)
def test_no_allocation_no_io_only_libm(exports, design):
    """The objects need nothing from outside but libm (and what GCC may emit for a copy loop)."""
    lib = build_library(exports[design].folder)
    objects = sorted(lib.parent.glob("*.o"))
    out = subprocess.run(["nm", *map(str, objects)], capture_output=True, text=True, check=True).stdout
    symbols = [line.split() for line in out.splitlines() if line.strip() and not line.endswith(":")]
    defined = {s[-1] for s in symbols if len(s) == 3}
    undefined = {s[-1] for s in symbols if len(s) == 2 and s[0] == "U"} - defined
    assert undefined <= LIBM | COMPILER_SUPPORT, undefined - LIBM - COMPILER_SUPPORT
    assert undefined & {"sqrt", "atan2"}  # it does call libm (the measurement mapping)


@needs_toolchain
@pytest.mark.parametrize("design", DESIGNS)
def test_no_recursion_and_only_static_stack(exports, design, tmp_path):
    """GCC's call graph of every source (-fcallgraph-info=su): no cycle, every frame of static size."""
    folder = exports[design].folder
    edges, frames = {}, []
    for src in sorted((folder / "src").glob("*.c")):
        obj = tmp_path / (src.stem + ".o")
        subprocess.run(["cc", "-std=c99", "-O2", "-fcallgraph-info=su", f"-I{folder / 'include'}", f"-I{folder / 'src'}",
                        "-c", str(src), "-o", str(obj)], check=True, cwd=tmp_path)
        text = obj.with_suffix(".ci").read_text()
        for a, b in re.findall(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', text):
            edges.setdefault(a.split(":")[-1], set()).add(b.split(":")[-1])
        frames += re.findall(r'\\n(\d+) bytes \((\w+)\)', text)
    assert frames and all(kind == "static" for _, kind in frames)
    state, order = {}, []

    def visit(node, path):
        if state.get(node) == 1:
            raise AssertionError(f"recursion: {' -> '.join(path + [node])}")
        if state.get(node) == 2:
            return
        state[node] = 1
        for nxt in edges.get(node, ()):
            visit(nxt, path + [node])
        state[node] = 2
    for node in list(edges):
        visit(node, [])
    assert max(int(n) for n, _ in frames) < 4096  # no frame larger than 4 KB


@pytest.mark.skipif(not shutil.which("arm-none-eabi-gcc"), reason="arm-none-eabi-gcc not installed "
                    "(Debian: apt-get install gcc-arm-none-eabi)")
@pytest.mark.parametrize("precision", ["double", "single"])
def test_cortex_m4f_build_is_warning_free_and_the_mpc_under_256_kb(exports, precision):
    sizes = {}
    for design in DESIGNS:
        folder = exports[design].folder
        lib = build_library(folder, precision=precision, cc="arm-none-eabi-gcc", ar="arm-none-eabi-ar",
                            cflags=" ".join(CORTEX_M4F_FLAGS), build=f"build-m4f-{precision}")
        sizes[design] = object_sizes(sorted(lib.parent.glob("*.o")), size_tool="arm-none-eabi-size")
    mpc = sum(s.total for s in sizes["mpc_cruise"])
    assert mpc < 256 * 1024
    assert all(s.data + s.bss == 0 for rows in sizes.values() for s in rows)  # the state is the caller's
    if precision == "single":  # single precision halves the tables
        assert sum(s.text for s in sizes["mpc_cruise"] if "data" in s.file) > 10000


def test_manifest_and_design_json(exports):
    lqr, mpc = exports["lqr_cruise"], exports["mpc_cruise"]
    m = json.loads((lqr.folder / "export.json").read_text())
    assert m["kind"] == "lqr" and m["prefix"] == "lqr_cruise" and m["sample_time"] == pytest.approx(0.005, rel=1e-15)
    assert set(m["sources"]) == {"src/lqr_cruise.c", "src/lqr_cruise_data.c"}
    table = load_schedule(lqr.folder / "design.json")
    assert np.array_equal(table.K_discrete, lqr.schedule.table().K_discrete)
    m = json.loads((mpc.folder / "export.json").read_text())
    assert (m["kind"], m["horizon"], m["constraint_tail"]) == ("mpc", 30, 30)
    assert json.loads((mpc.folder / "design.json").read_text())["format"] == "spherectl.mpc_design"
    data = (lqr.folder / "src" / "lqr_cruise_data.c").read_text()
    k = lqr.schedule.table().K_discrete
    assert c_number(k[7, 1, 2]) in data and float(c_number(k[7, 1, 2])) == k[7, 1, 2]  # 17 digits: exact


def test_what_cannot_be_exported_says_why(tmp_path):
    with pytest.raises(ParameterError, match="nonlinear"):
        export_c(builtin_path("controllers", "nmpc_track"), sc.preset(), tmp_path / "n")
    text = builtin_path("controllers", "mpc_cruise").read_text().replace('route = "condensed"', 'route = "cvxpy"') \
        .replace('solver = "daqp"', 'solver = "osqp"').replace("constraint_tail = 30", "constraint_tail = 0")
    (tmp_path / "lqr_cruise.toml").write_text(builtin_path("controllers", "lqr_cruise").read_text())
    (tmp_path / "m.toml").write_text(text)
    with pytest.raises(ParameterError, match="condensed"):
        export_c(tmp_path / "m.toml", sc.preset(), tmp_path / "m")
    for bad in ("9lqr", "Lqr", "static", "a-b", ""):
        with pytest.raises(ParameterError, match="C identifier"):
            c_identifier(bad)


CASADI_HARNESS = r"""
#include <stdio.h>
#include "lqr_cruise_model.h"
static const casadi_real *arg[lqr_cruise_dynamics_SZ_ARG];
static casadi_real *res[lqr_cruise_dynamics_SZ_RES];
static casadi_int iw[lqr_cruise_dynamics_SZ_IW + 1];
static casadi_real w[lqr_cruise_dynamics_SZ_W + 1];
int main(void)
{
    double x[13], u[2], p[NPARAM], xdot[13];
    int i;
    while (1) {
        for (i = 0; i < 13; ++i) if (scanf("%lf", &x[i]) != 1) return 0;
        for (i = 0; i < 2; ++i) if (scanf("%lf", &u[i]) != 1) return 2;
        for (i = 0; i < NPARAM; ++i) if (scanf("%lf", &p[i]) != 1) return 2;
        arg[0] = x; arg[1] = u; arg[2] = p; arg[3] = 0; res[0] = xdot;
        if (lqr_cruise_dynamics(arg, res, iw, w, 0)) return 3;
        for (i = 0; i < 13; ++i) printf("%.17g ", xdot[i]);
        printf("\n");
    }
}
"""


@needs_toolchain
def test_a_casadi_module_joins_the_library(exports, tmp_path):
    """The route for a model or an estimator in C: a named CasADi Function (here the simulation model's
    dynamics) as one more module, built with the controller by the same Makefile, warning-free, static
    work arrays, and equal to CasADi's own evaluation."""
    model = simulation_model()
    x, u, p = ca.SX.sym("x", model.nx), ca.SX.sym("u", 2), ca.SX.sym("p", len(sc.PARAM_NAMES))
    c = ca.SX.sym("c", 0)
    fn = ca.Function("lqr_cruise_dynamics", [x, u, p, c], [model.dynamics(x, u, p, c)], ["x", "u", "p", "c"], ["xdot"])
    lqr = exports["lqr_cruise"]
    modules = [lqr_module(lqr.schedule.table(), prefix="lqr_cruise", design="lqr_cruise"),
               casadi_module("model", [fn], prefix="lqr_cruise")]
    folder = tmp_path / "with_model"
    write_library(folder, modules, prefix="lqr_cruise", manifest={**lqr.manifest, "kind": "lqr"})
    lib = build_library(folder)
    src = tmp_path / "h.c"
    src.write_text(CASADI_HARNESS.replace("NPARAM", str(len(sc.PARAM_NAMES))))  # every robot parameter
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{folder / 'include'}", str(src), str(lib), "-lm",
                    "-o", str(tmp_path / "h")], check=True)
    rng = np.random.default_rng(3)
    params = sc.preset().to_vector()
    states = [sc.InitialCondition(speed=rng.uniform(0, 4), lean_deg=rng.uniform(-20, 20),
                                  tilt_deg=rng.uniform(-10, 10)).state(model, sc.preset()) for _ in range(5)]
    torques = rng.uniform(-10, 10, (5, 2))
    lines = [" ".join(repr(float(v)) for v in [*s, *t, *params]) for s, t in zip(states, torques)]
    out = subprocess.run([str(tmp_path / "h")], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True)
    got = np.array([[float(v) for v in line.split()] for line in out.stdout.splitlines()])
    want = np.array([np.asarray(fn(s, t, params, [])).ravel() for s, t in zip(states, torques)])
    assert got.shape == (5, 13) and np.max(np.abs(got - want)) < 1e-12 * max(1.0, np.max(np.abs(want)))
    with pytest.raises(ParameterError, match="must be named lqr_cruise_"):
        casadi_module("model", [model.dynamics], prefix="lqr_cruise")
