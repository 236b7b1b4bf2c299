"""Benchmark: one stage of the report (full settings, thesis parameters), this tree against a baseline
commit, each in its own process, alternately, wall and CPU seconds of the stage function alone.

Run:  python benchmarks/bench_report_stage.py checks [--baseline-ref c1eb8ba] [--repeat 2]
          [--out benchmarks/results/report_stage.json]

The baseline is exported with ``git archive`` into a temporary folder; both run with this interpreter
from their own source trees (``PYTHONPATH``), alternately, so that load affects both alike. Written
atomically, with the load average before and after each run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # this tree's spherectl for the atomic writer
from spherectl.fileio import atomic_write_json  # noqa: E402
from trees import export_commit, run_in_tree  # noqa: E402 -- benchmarks/trees.py, beside this script

CODE = """
import json, sys, time
from spherectl.model.params import preset
from spherectl.report import STAGES, ReportSettings
class Quiet:
    scenario_workers = 1
    def total(self, n): pass
    def step(self, text=""): pass
stage = {s.name: s for s in STAGES}[sys.argv[1]]
t0, c0 = time.perf_counter(), time.process_time()
stage.run(preset("thesis"), ReportSettings(), Quiet())
import spherectl
print(json.dumps({"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0, "spherectl": spherectl.__file__}))
"""


def run_once(tree: Path, stage: str) -> dict:
    return run_in_tree(tree, CODE, stage, what=f"stage {stage}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("stage")
    ap.add_argument("--baseline-ref", default="c1eb8ba")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "report_stage.json")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = export_commit(args.baseline_ref, Path(tmp))
        runs: dict[str, list] = {"baseline": [], "this": []}
        for i in range(args.repeat):
            for name, tree in (("baseline", base), ("this", ROOT)):
                r = run_once(tree, args.stage)
                runs[name].append(r)
                print(f"{name} run {i}: wall {r['wall_s']:.2f} s, CPU {r['cpu_s']:.2f} s "
                      f"(load {r['load_before'][0]:.2f} -> {r['load_after'][0]:.2f})", flush=True)
    med = {k: {m: statistics.median(r[m] for r in v) for m in ("wall_s", "cpu_s")} for k, v in runs.items()}
    result = {"stage": args.stage, "baseline_ref": args.baseline_ref, "cpus": os.cpu_count(), "runs": runs,
              "median": med, "speedup_cpu": med["baseline"]["cpu_s"] / med["this"]["cpu_s"],
              "speedup_wall": med["baseline"]["wall_s"] / med["this"]["wall_s"]}
    print(f"stage {args.stage}: CPU {med['baseline']['cpu_s']:.2f} s against {med['this']['cpu_s']:.2f} s "
          f"({result['speedup_cpu']:.2f}x), wall {result['speedup_wall']:.2f}x")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out, result, indent=1)


if __name__ == "__main__":
    main()
