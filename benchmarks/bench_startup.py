"""Benchmark: start-up of the ``spherectl`` command, whole process, against the start-up before the
package was split into lazy subpackages, side by side in the same run.

Run:  python benchmarks/bench_startup.py [--baseline-ref 4207da5] [--repeat 9] [--out benchmarks/results/startup.json]

The baseline is the commit *--baseline-ref* of this repository (default: the last commit with the
flat package, which imported python-control and scipy.signal eagerly), exported with ``git
archive`` into a temporary folder; both run with this interpreter and its installed packages, each
from its own source tree (``sys.path[0]``), alternately, so load affects both alike. Cases, each
a fresh process:

1. ``params``: ``spherectl params`` (the thesis preset printed), the issue's figure (goal < 0.5 s);
2. ``help``: ``spherectl --help``;
3. ``import``: ``import spherectl``.

Each figure is the median of ``--repeat`` runs; the load average at the start and end is recorded.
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
BASELINE_REF = "4207da5"

CASES = {
    "params": "from spherectl.cli import main; raise SystemExit(main(['params']))",
    "help": "from spherectl.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass",
    "import": "import spherectl",
}


def _export(ref: str, into: Path) -> Path:
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", ref, "spherectl"],
                             capture_output=True, check=True).stdout
    path = into / "baseline.tar"
    path.write_bytes(archive)
    with tarfile.open(path) as tar:
        tar.extractall(into, filter="data")
    return into


def _run(tree: Path, code: str) -> float:
    prelude = f"import sys; sys.path.insert(0, {str(tree)!r})\n"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", prelude + code], check=True, env=env, cwd=tempfile.gettempdir(),
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline-ref", default=BASELINE_REF)
    parser.add_argument("--repeat", type=int, default=9)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "startup.json")
    args = parser.parse_args(argv)
    load_start = os.getloadavg()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        baseline = _export(args.baseline_ref, Path(tmp))
        for name, code in CASES.items():
            _run(ROOT, code), _run(baseline, code)  # warm the file-system cache
            now, before = [], []
            for _ in range(args.repeat):
                now.append(_run(ROOT, code))
                before.append(_run(baseline, code))
            results[name] = {"spherectl_s": statistics.median(now), "baseline_s": statistics.median(before),
                             "speedup": statistics.median(before) / statistics.median(now)}
            r = results[name]
            print(f"{name:<7s} now {1e3 * r['spherectl_s']:7.1f} ms   before ({args.baseline_ref}) "
                  f"{1e3 * r['baseline_s']:7.1f} ms   {r['speedup']:.1f}x")
    load_end = os.getloadavg()
    print(f"load average {load_start[0]:.2f} at the start, {load_end[0]:.2f} at the end")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(f".{args.out.name}.tmp")  # atomically: a reader never sees half a file
    tmp.write_text(json.dumps({"baseline_ref": args.baseline_ref, "repeat": args.repeat, "cases": results,
                               "load_average": [load_start[0], load_end[0]], "python": sys.version}, indent=1))
    os.replace(tmp, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
