"""Benchmark: the main job, ``spherectl report --fresh`` (full settings, thesis parameters), whole process,
this tree against a baseline commit, side by side in the same run, and their ``report.json`` compared
number for number.

Run:  python benchmarks/bench_report.py [--baseline-ref 9dfb88c] [--repeat 1] [--workers 2] [--out benchmarks/results/report.json]

This tree runs with ``--workers N`` (default 2, the opt-in pool; the report's own default is serial,
``--workers 1``, since the pool measured 0.84x under load); ``--workers 1`` measures the serial path.

The baseline is the commit *--baseline-ref* (default: the last commit before issue 19, stages and
scenarios one after the other, the MPC condensed afresh every step), exported with ``git archive``
into a temporary folder; both run with this interpreter and its installed packages, each from its own
source tree (``sys.path[0]``), alternately, so that load affects both alike; each writes into its own
fresh folder. The compiled CasADi libraries (``~/.cache/spherectl``) are shared, as a user's are.
Recorded: wall seconds of each whole process, their ratio, the load average before and after each
run, the core count, and ``tools/compare_reports.py``'s verdict on the two ``report.json`` files
(timings and keys aside, every number must be equal).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BASELINE_REF = "9dfb88c"
CODE = ("import sys; from spherectl.cli import main; "
        "raise SystemExit(main(['report', '--out', sys.argv[1], '--quiet', '--fresh'] + sys.argv[2:]))")


def run_once(tree: Path, out: Path, extra: tuple[str, ...] = ()) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    before = os.getloadavg()
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CODE, str(out), *extra], cwd=out.parent, env=env,
                          capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"report from {tree} failed ({proc.returncode}):\n{proc.stdout[-2000:]}{proc.stderr[-2000:]}")
    return {"wall_s": wall, "load_before": list(before), "load_after": list(os.getloadavg())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-ref", default=BASELINE_REF)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2, help="this tree's --workers (the baseline has no such option)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "report.json")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base = tmp / "baseline"
        base.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.baseline_ref], check=True, capture_output=True)
        (tmp / "b.tar").write_bytes(archive.stdout)
        with tarfile.open(tmp / "b.tar") as tar:
            tar.extractall(base, filter="tar")
        runs = {"baseline": [], "this": []}
        for i in range(args.repeat):
            for name, tree, extra in (("baseline", base, ()), ("this", ROOT, ("--workers", str(args.workers)))):
                r = run_once(tree, tmp / f"{name}_{i}", extra)
                runs[name].append(r)
                print(f"{name} run {i}: {r['wall_s']:.1f} s (load {r['load_before'][0]:.2f} -> {r['load_after'][0]:.2f})",
                      flush=True)
        cmp = subprocess.run([sys.executable, str(ROOT / "tools" / "compare_reports.py"),
                              str(tmp / "baseline_0" / "report.json"), str(tmp / "this_0" / "report.json")],
                             capture_output=True, text=True)
    med = {k: statistics.median(r["wall_s"] for r in v) for k, v in runs.items()}
    result = {"cpus": os.cpu_count(), "baseline_ref": args.baseline_ref, "workers": args.workers, "runs": runs,
              "median_wall_s": med,
              "speedup": med["baseline"] / med["this"], "compare_reports": cmp.stdout.strip().splitlines()[-1],
              "reports_equal": cmp.returncode == 0}
    print(f"report --fresh: baseline {med['baseline']:.1f} s, this tree {med['this']:.1f} s: {result['speedup']:.2f}x "
          f"on {os.cpu_count()} cores (--workers {args.workers}); report.json: {result['compare_reports']}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp_out = args.out.with_name(f".{args.out.name}.tmp")
    tmp_out.write_text(json.dumps(result, indent=1))
    os.replace(tmp_out, args.out)


if __name__ == "__main__":
    main()
