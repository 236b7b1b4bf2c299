"""Benchmark: the main job, ``spherectl report --fresh`` (full settings, thesis parameters), whole process,
this tree against a baseline commit, side by side in the same run, and their ``report.json`` compared
number for number.

Run:  python benchmarks/bench_report.py [--baseline-ref 9dfb88c] [--no-baseline] [--repeat 1]
          [--modes serial,default,workers2] [--warm-up] [--quick] [--out benchmarks/results/report.json]

This tree runs in each of ``--modes`` (issue 19): ``default`` (no option: the report's default, the
uncached stages at once on one worker process per core), ``serial`` (``--workers 1``: stages and
their verification scenarios in turn, here), ``scenariosN`` (``--workers 1 --scenario-workers N``:
in turn, the LQR, MPC and estimation stages' verification scenarios on N worker processes) and
``workersN`` (``--workers N``: the uncached stages at once on N worker processes). The baseline runs
with no option (its own default: in turn, before this tree's default changed). ``--quick`` runs every report with ``--quick``
(the short settings; the baseline must know the option). The old ``--workers N`` option of this
benchmark is ``--modes workersN``.

The baseline is the commit *--baseline-ref* (default: the last commit before issue 19, stages and
scenarios one after the other, the MPC condensed afresh every step), exported with ``git archive``
into a temporary folder; both run with this interpreter and its installed packages, each from its own
source tree (``sys.path[0]``), alternately, so that load affects both alike; each writes into its own
fresh folder. The compiled CasADi libraries (``~/.cache/spherectl``) are shared, as a user's are; a
tree's first run compiles its own (9dfb88c's MPC stage: 138.9 s instead of about 31 s), so measure
with ``--warm-up`` (each case once with ``--quick`` first, unrecorded) or ``--repeat 2``.
Recorded: wall seconds of each whole process, their ratio, its CPU seconds (of the report process
and the children it waited for: not the pool's workers, which the fork server starts), each stage's
own seconds and their sum over the stages every run has (the stages the baseline has too; on the
pool two stages share the cores, so their seconds are longer), the load average before and after each run, the core count, and ``tools/compare_reports.py``'s verdict on the two ``report.json`` files
(timings and keys aside, every number must be equal): the baseline's and every mode's against
the ``serial`` mode's (or the first mode's). Written atomically.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # this tree's spherectl for the atomic writer
from spherectl.fileio import atomic_write_json  # noqa: E402

BASELINE_REF = "9dfb88c"
CODE = ("import sys; from spherectl.cli import main; "
        "raise SystemExit(main(['report', '--out', sys.argv[1], '--quiet', '--fresh'] + sys.argv[2:]))")


def run_once(tree: Path, out: Path, extra: tuple[str, ...] = ()) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    before = os.getloadavg()
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CODE, str(out), *extra], cwd=out.parent, env=env,
                          capture_output=True, text=True)
    wall = time.perf_counter() - start
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"report from {tree} failed ({proc.returncode}):\n{proc.stdout[-2000:]}{proc.stderr[-2000:]}")
    stages = json.loads((out / "report.json").read_text())["summary"]["stages"]
    return {"wall_s": wall, "cpu_s": (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime),
            "stage_seconds": {s["name"]: s["seconds"] for s in stages},
            "load_before": list(before), "load_after": list(os.getloadavg())}


def mode_options(mode: str) -> tuple[str, ...]:
    """The command-line options of one ``--modes`` entry (module docstring)."""
    if mode == "default":
        return ()
    if mode == "serial":
        return ("--workers", "1")
    m = re.fullmatch(r"(scenarios|workers)([1-9][0-9]*)", mode)
    if m is None:
        raise SystemExit(f"bench_report: mode {mode!r} is not one of default, serial, scenariosN, workersN (N >= 1)")
    if m.group(1) == "scenarios":
        return ("--workers", "1", "--scenario-workers", m.group(2))
    return ("--workers", m.group(2))


def compare(a: Path, b: Path) -> dict:
    cmp = subprocess.run([sys.executable, str(ROOT / "tools" / "compare_reports.py"), str(a / "report.json"),
                          str(b / "report.json")], capture_output=True, text=True)
    return {"verdict": (cmp.stdout.strip().splitlines() or [cmp.stderr.strip()])[-1], "equal": cmp.returncode == 0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-ref", default=BASELINE_REF)
    ap.add_argument("--no-baseline", action="store_true", help="this tree's modes only")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--modes", default="serial,default", help="this tree's runs (module docstring)")
    ap.add_argument("--quick", action="store_true", help="every report with --quick")
    ap.add_argument("--warm-up", action="store_true",
                    help="first run every case once with --quick, unrecorded: a tree whose CasADi C libraries are "
                         "not cached yet (a baseline's first run) compiles them then, not in the measured run")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "report.json")
    args = ap.parse_args()
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    cases = [(m, ROOT, mode_options(m)) for m in modes]
    quick = ("--quick",) if args.quick else ()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if not args.no_baseline:
            base = tmp / "baseline"
            base.mkdir()
            archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.baseline_ref], check=True,
                                     capture_output=True)
            (tmp / "b.tar").write_bytes(archive.stdout)
            with tarfile.open(tmp / "b.tar") as tar:
                tar.extractall(base, filter="tar")
            cases.insert(0, ("baseline", base, ()))
        if args.warm_up:
            for name, tree, extra in cases:
                r = run_once(tree, tmp / f"warmup_{name}", ("--quick", *extra))
                print(f"{name} warm-up (--quick, not recorded): {r['wall_s']:.1f} s", flush=True)
        runs: dict[str, list] = {name: [] for name, _, _ in cases}
        for i in range(args.repeat):
            for name, tree, extra in cases:  # alternately, so that load affects every case alike
                r = run_once(tree, tmp / f"{name}_{i}", (*quick, *extra))
                runs[name].append(r)
                print(f"{name} run {i}: {r['wall_s']:.1f} s (load {r['load_before'][0]:.2f} -> {r['load_after'][0]:.2f})",
                      flush=True)
        ref = "serial" if "serial" in modes else modes[0]
        comparisons = {name: compare(tmp / f"{ref}_0", tmp / f"{name}_0") for name, _, _ in cases if name != ref}
    med = {k: statistics.median(r["wall_s"] for r in v) for k, v in runs.items()}
    # the stages the baseline has too, as each run's own stage times add up (issue 18: "no more than 10 % slower")
    common = (set.intersection(*(set(r["stage_seconds"]) for v in runs.values() for r in v)) if runs else set())
    common_s = {k: statistics.median(sum(r["stage_seconds"][n] for n in common) for r in v) for k, v in runs.items()}
    result = {"cpus": os.cpu_count(), "baseline_ref": None if args.no_baseline else args.baseline_ref,
              "modes": modes, "quick": args.quick, "runs": runs, "median_wall_s": med,
              "speedup_over_baseline": ({m: med["baseline"] / med[m] for m in modes} if "baseline" in med else {}),
              "speedup_over_serial": ({m: med["serial"] / med[m] for m in modes if m != "serial"}
                                      if "serial" in med else {}),
              "common_stages": sorted(common), "common_stage_seconds": common_s,
              "compare_reports_against": ref, "compare_reports": comparisons,
              "reports_equal": all(c["equal"] for c in comparisons.values())}
    print(f"report --fresh{' --quick' if args.quick else ''} on {os.cpu_count()} cores, median wall: "
          + ", ".join(f"{k} {v:.1f} s" for k, v in med.items()))
    print("stages both have (" + ", ".join(sorted(common)) + "), summed stage seconds: "
          + ", ".join(f"{k} {v:.1f} s" for k, v in common_s.items()))
    print("CPU seconds (the report process, not its pool workers): " + ", ".join(
        f"{k} {statistics.median(r['cpu_s'] for r in v):.1f} s" for k, v in runs.items()))
    for key in ("speedup_over_baseline", "speedup_over_serial"):
        if result[key]:
            print(f"{key}: " + ", ".join(f"{k} {v:.2f}x" for k, v in result[key].items()))
    for name, c in comparisons.items():
        print(f"report.json {name} against {ref}: {c['verdict']}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out, result, indent=1)


if __name__ == "__main__":
    main()
