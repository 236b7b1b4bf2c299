"""Mutation testing of the core closed-loop modules: mutmut's generated mutants, and hand-made ones.

Not part of CI (too slow); run before closing a behaviour-changing issue::

    pip install -e '.[test,mutation]'
    python tools/mutation.py mutmut [PATTERN ...]      # mutmut run over [tool.mutmut] (pyproject.toml)
    python tools/mutation.py recheck [--only PATTERN]  # mutmut's survivors against the slow modules too
    python tools/mutation.py hand [--only NAME ...]    # the hand-made mutants below, one at a time
    python tools/mutation.py summary                   # kill rates and survivors of both, as Markdown

``mutmut``: the modules and the tests are those of ``[tool.mutmut]`` in ``pyproject.toml``; PATTERN
selects mutants by name (``"spherectl.control.verification.x_step_metrics*"``), so a long run can
go in chunks (results accumulate in ``mutants/``). ``recheck``: each mutant mutmut saw survive is run
again (``MUTANT_UNDER_TEST``) against :data:`RECHECK_TESTS` -- the selection plus the slow closed-loop
modules left out of it -- with the tests as they are now (copied into ``mutants/tests``), so a
survivor killed by a later test or by a slow module is told apart from a real survivor. ``hand``: each mutant of :data:`HAND_MUTANTS` is
one textual replacement in one library file, applied to a copy of the working tree (in a temporary
folder, so the checkout is never changed); the tests named for it run there with ``-x``, and the
first failing test is recorded as the killer. Results go to ``.mutation/hand.json``; ``summary``
prints both results as the Markdown of ``tools/mutation_results.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / ".mutation"
OUT_MUTMUT = ROOT / "mutants"
COPY = ("spherectl", "tests", "controllers", "examples", "analyses", "pyproject.toml")


@dataclass(frozen=True)
class HandMutant:
    """One plausible bug: *old* replaced by *new* (exactly once) in *path*; *tests* run against it."""

    name: str
    kind: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]


V, S, B, C, A = ("spherectl/control/verification.py", "spherectl/control/schedule.py",
                 "spherectl/control/mpc/base.py", "spherectl/control/mpc/condensed.py",
                 "spherectl/testing/assertions.py")
T_CRIT = "tests/test_verification_criteria.py"
T_PRED = "tests/test_closed_loop_prediction.py"
T_DET = "tests/test_detuned_controllers.py"
T_SOFT = "tests/test_mpc_soft_limits.py"
RECHECK_TESTS: dict[str, tuple[str, ...]] = {
    "spherectl.control.verification": (T_CRIT, "tests/test_verification.py", T_DET),
    "spherectl.control.schedule": (T_PRED, "tests/test_schedule.py", T_DET, "tests/test_mpc.py"),
    "spherectl.control.lqr": ("tests/test_lqr.py", T_PRED, "tests/test_schedule.py"),
    "spherectl.control.mpc": (T_SOFT, T_PRED, "tests/test_mpc.py", "tests/test_nmpc.py"),
    "spherectl.testing": (T_CRIT, "tests/test_testing.py"),
}
"""The tests a survivor of a module is run against again: that module's fast behaviour tests and the
slow closed-loop modules that the mutmut selection leaves out."""


HAND_MUTANTS: tuple[HandMutant, ...] = (
    HandMutant("cruise_band_x10", "threshold loosened tenfold", V, "band = 0.05 * lean_deg", "band = 0.5 * lean_deg",
               (T_CRIT,)),
    HandMutant("mismatch_speed_error_x10", "threshold loosened tenfold", V,
               'abs(o.metrics["final_speed_error_m_s"]) < 0.05', 'abs(o.metrics["final_speed_error_m_s"]) < 0.5',
               (T_CRIT,)),
    HandMutant("speed_error_x10", "threshold loosened tenfold", V, "rise_s=3.0, error_m_s=0.02",
               "rise_s=3.0, error_m_s=0.2", (T_CRIT, T_DET)),
    HandMutant("speed_overshoot_x10", "threshold loosened tenfold", V, "step_time=8.0, overshoot_pct=20.0",
               "step_time=8.0, overshoot_pct=200.0", (T_CRIT,)),
    HandMutant("speed_rise_x10", "threshold loosened tenfold", V, "rise_s=3.0, error_m_s=0.02",
               "rise_s=30.0, error_m_s=0.02", (T_CRIT,)),
    HandMutant("heading_settle_x10", "threshold loosened tenfold", V, "duration=12.0, settle_s=8.0",
               "duration=12.0, settle_s=80.0", (T_CRIT,)),
    HandMutant("heading_overshoot_x10", "threshold loosened tenfold", V, "settle_s=8.0,\n                  overshoot_pct=10.0",
               "settle_s=8.0,\n                  overshoot_pct=100.0", (T_CRIT,)),
    HandMutant("figure_eight_rms_x10", "threshold loosened tenfold", V, "rms_deg=5.0, peak_deg=15.0",
               "rms_deg=50.0, peak_deg=15.0", (T_CRIT,)),
    HandMutant("figure_eight_peak_x10", "threshold loosened tenfold", V, "rms_deg=5.0, peak_deg=15.0",
               "rms_deg=5.0, peak_deg=150.0", (T_CRIT,)),
    HandMutant("push_recovery_x10", "threshold loosened tenfold", V, "duration=14.0, recover_s=5.0",
               "duration=14.0, recover_s=50.0", (T_CRIT,)),
    HandMutant("push_band_x10", "settling band widened tenfold", V, "band_deg=0.5):", "band_deg=5.0):", (T_CRIT,)),
    HandMutant("mismatch_fraction_tenth", "threshold changed tenfold", V, "def _mismatch(controller, params, *, fraction=0.2",
               "def _mismatch(controller, params, *, fraction=0.02", (T_CRIT, "tests/test_verification.py")),
    HandMutant("rise_from_the_step", "metric from the step instead of 10-90 %", V,
               '"rise_time_s": first(0.9) - first(0.1)', '"rise_time_s": first(0.9)', (T_CRIT,)),
    HandMutant("rise_10_to_100", "metric levels wrong", V, '"rise_time_s": first(0.9) - first(0.1)',
               '"rise_time_s": first(1.0) - first(0.1)', (T_CRIT,)),
    HandMutant("settling_band_x10", "settling band widened tenfold", V, 'settling_time(tt, yy - 1.0, 0.02)',
               'settling_time(tt, yy - 1.0, 0.2)', (T_CRIT,)),
    HandMutant("steady_state_window_half", "metric window wrong", V, "tail = tt >= tt[-1] - 1.0",
               "tail = tt >= tt[-1] - 0.5", (T_CRIT,)),
    HandMutant("overshoot_of_the_final_value", "metric formula wrong", V, "100.0 * (np.max(yy) - 1.0)",
               "100.0 * (np.max(yy) - yy[-1])", (T_CRIT,)),
    HandMutant("settling_first_entry", "metric formula wrong", V, "return float(t[outside[-1] + 1])",
               "return float(t[outside[0] + 1])", (T_CRIT,)),
    HandMutant("rms_as_mean_abs", "metric formula wrong", V, "float(np.sqrt(np.mean(v * v)))",
               "float(np.mean(np.abs(v)))", (T_CRIT,)),
    HandMutant("criterion_and_to_or", "criterion logic", V, "ok = ok and rec <= recover_s", "ok = ok or rec <= recover_s",
               (T_CRIT,)),
    HandMutant("cruise_settle_le_tenfold_duration", "threshold loosened tenfold", V, "ts < duration, metrics",
               "ts < 10 * duration, metrics", (T_CRIT,)),
    HandMutant("condensed_quadratic_penalty_half", "soft-limit penalty halved", C,
               "self.h_slack = np.array([2.0 * m * q", "self.h_slack = np.array([1.0 * m * q", (T_SOFT,)),
    HandMutant("condensed_linear_penalty_half", "soft-limit penalty halved", C,
               "self.g_slack = np.array([m * lin", "self.g_slack = np.array([0.5 * m * lin", (T_SOFT,)),
    HandMutant("condensed_penalty_one_stage", "soft-limit penalty per stage wrong", C,
               "stages = [n] + ([1] if self.tail else [])", "stages = [1] + ([1] if self.tail else [])", (T_SOFT,)),
    HandMutant("condensed_tail_weight_n", "soft-limit penalty of the tail wrong", C,
               "stages = [n] + ([1] if self.tail else [])", "stages = [n] + ([n] if self.tail else [])", (T_SOFT,)),
    HandMutant("condensed_lean_uses_state_weights", "soft-limit penalty wrong", C,
               '("lean", STATE_INDEX["lean"], lim.lean_penalty_linear, lim.lean_penalty_quadratic)',
               '("lean", STATE_INDEX["lean"], lim.state_penalty_linear, lim.lean_penalty_quadratic)', (T_SOFT,)),
    HandMutant("condensed_lower_bounds_dropped", "soft limit one-sided", C,
               "daqp.solve(hmat, gvec, a, hi, lo, np.zeros(len(hi), dtype=np.int32), **kw)",
               "daqp.solve(hmat, gvec, a, hi, None, np.zeros(len(hi), dtype=np.int32), **kw)", (T_SOFT,)),
    HandMutant("recorded_slack_includes_lean", "slack record wrong", C,
               'if name != "lean"]  # the horizon\'s', 'if name != "LEAN"]  # the horizon\'s', (T_SOFT,)),
    HandMutant("condensed_tail_offset_sign", "prediction offset wrong", C, "gk, xk = a @ gk, a @ xk + c_last",
               "gk, xk = a @ gk, a @ xk - c_last", (T_SOFT,)),
    HandMutant("condensed_rate_limit_per_second", "rate limit with wrong units", C,
               "self.rate = lim.torque_rate * mpc.sample_time", "self.rate = lim.torque_rate / mpc.sample_time",
               ("tests/test_mpc.py",)),
    HandMutant("sparse_linear_penalty_half", "soft-limit penalty halved", B,
               "cost = cost + lim.state_penalty_linear * cp.sum(s)",
               "cost = cost + 0.5 * lim.state_penalty_linear * cp.sum(s)", (T_SOFT,)),
    HandMutant("margin_loosened", "limit tightening with the wrong sign", B,
               "math.radians(deg) * (1.0 - self.limits.state_margin)",
               "math.radians(deg) * (1.0 + self.limits.state_margin)", (T_SOFT, "tests/test_mpc.py")),
    HandMutant("lqr_output_one_sample_late", "controller output applied one sample late", S,
               "        self.integral += step\n        return u\n",
               "        self.integral += step\n        late, self._late = getattr(self, '_late', u), u\n"
               "        return late\n", (T_PRED,)),
    HandMutant("mpc_output_one_sample_late", "controller output applied one sample late", B,
               "        self._u_prev = u_abs.copy()\n        return u_abs\n",
               "        late = u_abs if self._u_prev is None else self._u_prev\n"
               "        self._u_prev = u_abs.copy()\n        return late\n", (T_PRED,)),
    HandMutant("simulator_hold_one_sample_late", "controller output applied one sample late",
               "spherectl/simulation/simulator.py",
               "                xs = stepper(x, u, self.constants, h, self._pvec)\n            except RuntimeError as exc:",
               "                xs = stepper(x, run.u[-2] if len(run.u) > 1 else u, self.constants, h, self._pvec)\n"
               "            except RuntimeError as exc:", (T_PRED,)),
    HandMutant("lqr_integrator_seconds", "speed-error integrator with wrong units", S,
               "step = self.sample_time * (m[\"forward_speed\"] - ref.speed)", "step = (m[\"forward_speed\"] - ref.speed)",
               (T_PRED,)),
    HandMutant("lqr_integrator_axle_rate", "speed-error integrator with wrong units", S,
               "step = self.sample_time * (m[\"forward_speed\"] - ref.speed)",
               "step = self.sample_time * (m[\"forward_speed\"] - ref.speed) / tab.shell_radius", (T_PRED,)),
    HandMutant("mpc_integrator_axle_rate", "speed-error integrator with wrong units", B,
               "step = self.sample_time * (speed - stages[0].speed)",
               "step = self.sample_time * (speed - stages[0].speed) / self.table.shell_radius", (T_PRED,)),
    HandMutant("design_integrator_without_ts", "speed-error integrator with wrong units", "spherectl/control/lqr.py",
               "ad[i, plant] = ts * self.A[i, plant]", "ad[i, plant] = self.A[i, plant]", (T_PRED,)),
    HandMutant("design_integrator_of_axle_rate", "speed-error integrator with wrong units", "spherectl/control/lqr.py",
               'PLANT_STATES.index("axle_rate")] = op.params.shell_radius', 'PLANT_STATES.index("axle_rate")] = 1.0',
               (T_PRED,)),
    HandMutant("anti_windup_inverted", "anti-windup wrong", S, "(np.sign(push) == np.sign(u_raw))",
               "(np.sign(push) != np.sign(u_raw))", ("tests/test_schedule.py",)),
    HandMutant("limit_tolerance_x10", "threshold loosened tenfold", "spherectl/control/mpc/design.py",
               '"drive_torque_nm": 1e-4 * limits.drive_torque', '"drive_torque_nm": 1e-3 * limits.drive_torque',
               (T_CRIT,)),
    HandMutant("closed_loop_bound_x10", "assertion bound loosened tenfold", A, "(hi is not None and not value <= hi)",
               "(hi is not None and not value <= 10 * hi)", (T_CRIT,)),
    HandMutant("closed_loop_ignores_criterion", "assertion logic", A, "    if not outcome.passed:\n        runs",
               "    if False:\n        runs", (T_CRIT,)),
)


def _copy_tree(dest: Path) -> None:
    for name in COPY:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dest / name, symlinks=True, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(src, dest / name)


def run_hand(only=None) -> list[dict]:
    """Apply each hand-made mutant in a fresh copy, run its tests; one result dict per mutant."""
    OUT.mkdir(exist_ok=True)
    path = OUT / "hand.json"
    results = {r["name"]: r for r in json.loads(path.read_text())} if path.exists() else {}
    for m in HAND_MUTANTS:
        if only and m.name not in only:
            continue
        with tempfile.TemporaryDirectory(prefix=f"mutant_{m.name}_") as tmp:
            tmp = Path(tmp)
            _copy_tree(tmp)
            target = tmp / m.path
            text = target.read_text()
            if text.count(m.old) != 1:
                raise SystemExit(f"mutant {m.name}: the text to replace occurs {text.count(m.old)} times in {m.path}")
            target.write_text(text.replace(m.old, m.new))
            start = time.perf_counter()
            env = dict(os.environ, PYTHONPATH=str(tmp))
            proc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-rf",
                                   *m.tests], cwd=tmp, env=env, capture_output=True, text=True)
            seconds = time.perf_counter() - start
        failed = re.findall(r"^FAILED (\S+)", proc.stdout, flags=re.M)
        errors = re.findall(r"^ERROR (\S+)", proc.stdout, flags=re.M)
        results[m.name] = {"name": m.name, "kind": m.kind, "path": m.path, "killed": proc.returncode != 0,
                           "killed_by": (failed or errors or [""])[0], "returncode": proc.returncode,
                           "seconds": round(seconds, 1), "old": m.old, "new": m.new}
        print(f"{m.name}: {'killed by ' + results[m.name]['killed_by'] if proc.returncode else 'SURVIVED'} "
              f"({seconds:.0f} s)", flush=True)
        path.write_text(json.dumps(list(results.values()), indent=1))
    return list(results.values())


def run_mutmut(patterns, max_children=None) -> int:
    """``mutmut run`` over the configured modules (optionally only the mutants matching *patterns*)."""
    cmd = [sys.executable, "-m", "mutmut", "run", *patterns]
    if max_children:
        cmd += ["--max-children", str(max_children)]
    return subprocess.run(cmd, cwd=ROOT).returncode


def mutmut_results() -> dict[str, int | None]:
    """Mutant name -> the exit code of its tests (0: survived, None: not run), from ``mutants/*.meta``."""
    out: dict[str, int | None] = {}
    for meta in sorted(OUT_MUTMUT.glob("**/*.py.meta")):
        out.update(json.loads(meta.read_text())["exit_code_by_key"])
    return out


def recheck(only=None, out_name: str = "recheck.json", copy_tests: bool = True) -> list[dict]:
    """Run the survivors of the last mutmut run (those matching the fnmatch patterns *only*, default
    all) against their module's :data:`RECHECK_TESTS`, with the tests as they are now."""
    import fnmatch

    if copy_tests:
        shutil.rmtree(OUT_MUTMUT / "tests")
        shutil.copytree(ROOT / "tests", OUT_MUTMUT / "tests", ignore=shutil.ignore_patterns("__pycache__"))
    OUT.mkdir(exist_ok=True)
    path = OUT / out_name
    results = {r["name"]: r for r in json.loads(path.read_text())} if path.exists() else {}
    for name in sorted(k for k, v in mutmut_results().items() if v == 0):
        if only and not any(fnmatch.fnmatchcase(name, pat) for pat in only):
            continue
        tests = next(t for prefix, t in RECHECK_TESTS.items() if name.startswith(prefix))
        env = dict(os.environ, MUTANT_UNDER_TEST=name, PYTHONPATH=str(OUT_MUTMUT))
        proc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-rf", *tests],
                              cwd=OUT_MUTMUT, env=env, capture_output=True, text=True)
        failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", proc.stdout, flags=re.M)
        results[name] = {"name": name, "killed": proc.returncode != 0, "killed_by": (failed or [""])[0]}
        print(f"{name}: {'killed by ' + results[name]['killed_by'] if proc.returncode else 'SURVIVED'}", flush=True)
        path.write_text(json.dumps(list(results.values()), indent=1))
    return list(results.values())


def summary() -> str:
    """Markdown of the last results of both kinds."""
    lines = []
    res = mutmut_results()
    tested = {k: v for k, v in res.items() if v is not None}
    if tested:
        survived = sorted(k for k, v in tested.items() if v == 0)
        rechecked = {r["name"]: r for path in sorted(OUT.glob("recheck*.json")) for r in json.loads(path.read_text())}
        later = [k for k in survived if rechecked.get(k, {}).get("killed")]
        lines.append(f"mutmut: {len(tested)} of {len(res)} generated mutants run; {len(tested) - len(survived)} killed "
                     f"by the selected tests ({100 * (len(tested) - len(survived)) / len(tested):.1f} %), "
                     f"{len(later)} more by the recheck ({100 * (len(tested) - len(survived) + len(later)) / len(tested):.1f} %)")
        lines += [f"- `{k}`: " + (f"killed by `{rechecked[k]['killed_by']}`" if k in later else "SURVIVED")
                  for k in survived]
    path = OUT / "hand.json"
    if path.exists():
        hand = json.loads(path.read_text())
        killed = sum(r["killed"] for r in hand)
        lines.append(f"hand-made: {killed} of {len(hand)} killed")
        lines += [f"| `{r['name']}` | {r['kind']} | `{r['path']}` | "
                  f"{'`' + r['killed_by'] + '`' if r['killed'] else 'SURVIVED'} |" for r in hand]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p_m = sub.add_parser("mutmut", help="mutmut run over [tool.mutmut]")
    p_m.add_argument("patterns", nargs="*")
    p_m.add_argument("--max-children", type=int, default=None)
    p_h = sub.add_parser("hand", help="the hand-made mutants")
    p_h.add_argument("--only", nargs="*", default=None)
    p_r = sub.add_parser("recheck", help="mutmut's survivors against RECHECK_TESTS")
    p_r.add_argument("--only", nargs="*", default=None, help="fnmatch patterns of mutant names")
    p_r.add_argument("--out", default="recheck.json", help="results file in .mutation/ (one per parallel run)")
    p_r.add_argument("--keep-tests", action="store_true", help="do not copy tests/ into mutants/ again")
    sub.add_parser("summary", help="print the results as Markdown")
    args = parser.parse_args(argv)
    if args.command == "mutmut":
        return run_mutmut(args.patterns, args.max_children)
    if args.command == "recheck":
        recheck(args.only, args.out, not args.keep_tests)
        return 0
    if args.command == "hand":
        results = run_hand(args.only)
        return 0 if all(r["killed"] for r in results) else 1
    print(summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
