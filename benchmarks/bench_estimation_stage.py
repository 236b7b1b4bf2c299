"""Benchmark: the report's ``estimation`` stage (issue 16's output-feedback runs), this tree against a baseline commit.

    python benchmarks/bench_estimation_stage.py [--baseline-ref c1eb8ba] [--repeat 1] [--out benchmarks/results]

The stage (:func:`spherectl.report.estimation.estimation_stage`, full :class:`~spherectl.report.settings.ReportSettings`,
thesis parameters) is mostly the EKF in the loop of every verification scenario. The baseline commit is
exported with ``git archive`` into a temporary folder; each tree runs the stage in its own process from its
own source (``sys.path[0]``), this interpreter and packages, alternately (baseline, this tree, ...), so that
load affects both alike. The compiled CasADi libraries are shared (``~/.cache/spherectl``); one untimed
warm-up run of each tree compiles them first (``--no-warm-up`` skips it). Recorded: the wall seconds of
each stage, their ratio, the criteria passed, the load average before and after each run. Written
atomically to ``estimation_stage.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from spherectl.fileio import atomic_write_json  # noqa: E402 -- after the path of this tree

BASELINE_REF = "c1eb8ba"  # the last commit before the EKF step's savings
CHILD = """
import os, sys, time, json
sys.path.insert(0, sys.argv[1]); os.chdir(sys.argv[1])
import spherectl as sc
from spherectl.report.estimation import estimation_stage
from spherectl.report.settings import ReportSettings
class Progress:
    def total(self, n): pass
    def step(self, text): pass
t0 = time.perf_counter()
out = estimation_stage(sc.preset(), ReportSettings(), Progress())
print(json.dumps({"seconds": time.perf_counter() - t0, "passed": sum(bool(c["passed"]) for c in out.criteria),
                  "criteria": len(out.criteria), "spherectl": sc.__file__}))
"""


def _run(tree: Path) -> dict:
    before = list(os.getloadavg())
    proc = subprocess.run([sys.executable, "-c", CHILD, str(tree)], capture_output=True, text=True, check=True)
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    return {**result, "load_before": before, "load_after": list(os.getloadavg())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-ref", default=BASELINE_REF)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--no-warm-up", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_estimation_stage_") as tmp:
        base = Path(tmp) / "baseline"
        base.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.baseline_ref], capture_output=True, check=True)
        with tarfile.open(fileobj=__import__("io").BytesIO(archive.stdout)) as tar:
            tar.extractall(base, filter="tar")
        trees = {"baseline": base, "this_tree": ROOT}
        if not args.no_warm_up:
            for tree in trees.values():
                _run(tree)
        runs = {name: [] for name in trees}
        for _ in range(args.repeat):
            for name, tree in trees.items():
                runs[name].append(_run(tree))
                print(f"{name}: {runs[name][-1]['seconds']:.1f} s, {runs[name][-1]['passed']} of "
                      f"{runs[name][-1]['criteria']} criteria, load {runs[name][-1]['load_before'][0]:.1f}", flush=True)
    best = {name: min(r["seconds"] for r in rs) for name, rs in runs.items()}
    out = {"benchmark": "estimation_stage", "baseline_ref": args.baseline_ref, "runs": runs,
           "ratio_baseline_over_this_tree": best["baseline"] / best["this_tree"], "cpus": os.cpu_count(),
           "started": time.strftime("%Y-%m-%d %H:%M:%S")}
    path = atomic_write_json(args.out / "estimation_stage.json", out, indent=1)
    print(f"baseline {best['baseline']:.1f} s, this tree {best['this_tree']:.1f} s: "
          f"{out['ratio_baseline_over_this_tree']:.2f}x; wrote {path}")


if __name__ == "__main__":
    main()
