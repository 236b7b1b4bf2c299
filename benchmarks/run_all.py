"""Every benchmark once, in a short quiet-run mode, and one summary table of their ratios (issue 19).

    python benchmarks/run_all.py [--out benchmarks/results/run_all] [--only mpc,sweep] [--full] [--time-scale 1]

Runs each ``benchmarks/bench_*.py`` as its own process, one after the other (never two at once, so
none competes with another), with short settings that keep the whole run under about ten minutes
on a quiet 2-core machine (``--full``: each benchmark's own defaults, much longer). Each writes its
JSON into ``OUT/`` (benchmarks without a JSON output leave their printed log only); its output goes
to ``OUT/<name>.log``. For each benchmark the summary records the exit status, the wall time of its
process, the 1-minute load average before and after it, and every ratio (a number under a key
that names a ratio) and goal (a boolean under ``goals``) of its JSON (without a JSON: its printed
lines that state a ratio). Written atomically:
``OUT/summary.json`` and ``OUT/summary.md`` (a markdown table with the command that made it, for
the README). A benchmark that fails or runs past its time limit is recorded as such; the others
still run. Ratios are meaningful only side by side in one process or one run; read the load
average beside them (a quiet machine: below about 0.5 per core).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # a checkout without an install
from spherectl.fileio import atomic_write_json, atomic_write_text  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

# name: (arguments of the quick run, arguments of --full, JSON file it writes into OUT, time limit [s])
# {out} is OUT; benchmarks that take a file get OUT/<name>.json.
BENCHMARKS: dict[str, tuple[list[str], list[str], str | None, float]] = {
    "startup": (["--repeat", "3", "--out", "{out}/startup.json"], ["--out", "{out}/startup.json"], "startup.json", 120),
    "model": (["--processes", "1", "--out", "{out}/model.json"], ["--out", "{out}/model.json"], "model.json", 360),
    "sweep": (["--baseline-speeds", "100", "--out", "{out}/sweep.json"], ["--out", "{out}/sweep.json"], "sweep.json",
              240),
    "simulate": (["--repeat", "3", "--out", "{out}/simulate.json"], ["--out", "{out}/simulate.json"], "simulate.json",
                 120),
    "lqr": (["--repeat", "3", "--out", "{out}/lqr.json"], ["--out", "{out}/lqr.json"], "lqr.json", 120),
    "step": (["--repeat", "3", "--duration", "1", "--out", "{out}/step.json"], ["--out", "{out}/step.json"],
             "step.json", 180),
    "mpc": (["--duration", "1", "--out", "{out}"], ["--out", "{out}"], "mpc.json", 420),
    "ekf": (["--steps", "200", "--out", "{out}"], ["--out", "{out}"], "ekf.json", 120),
    "mpc_overhead": (["--repeat", "1", "--out", "{out}/mpc_overhead.json"], ["--out", "{out}/mpc_overhead.json"],
                     "mpc_overhead.json", 240),
    "ekf_loop": (["--pairs", "1", "--runs", "2", "--out", "{out}/ekf_loop.json"], ["--out", "{out}/ekf_loop.json"],
                 "ekf_loop.json", 240),
    "export": (["--quick", "--no-ekf", "--out", "{out}"], ["--out", "{out}"], "export.json", 240),
    "export_ekf": (["--repetitions", "5", "--duration", "2", "--no-compiled", "--out", "{out}"], ["--out", "{out}"],
                   "export_ekf.json", 300),
    "identify": (["--repeat", "1"], [], None, 180),
    "study": (["--light", "100", "--heavy", "16", "--out", "{out}/study.json"], ["--out", "{out}/study.json"],
              "study.json", 240),
    "report_page": ([], [], None, 240),
    "report_figures": (["--repeat", "1", "--out", "{out}/report_figures.json"], ["--out", "{out}/report_figures.json"],
                       "report_figures.json", 240),
    "estimation_stage": (["--no-warm-up", "--out", "{out}"], ["--out", "{out}"], "estimation_stage.json", 600),
    "report_stage": (["checks", "--repeat", "1", "--out", "{out}/report_stage.json"],
                     ["checks", "--out", "{out}/report_stage.json"], "report_stage.json", 300),
    "report": (["--quick", "--modes", "serial,default", "--out", "{out}/report.json"], ["--out", "{out}/report.json"],
               "report.json", 480),
}


_RATIO_KEY = re.compile(r"(^|[._])ratio|speedup|_over_")


def ratios_and_goals(data, path: str = "") -> tuple[dict, dict]:
    """Every numeric leaf under a key naming a ratio (a word ``ratio...``, ``speedup``, ``_over_``) and every
    boolean leaf under ``goals``, by dotted path."""
    ratios, goals = {}, {}
    if isinstance(data, dict):
        for key, value in data.items():
            sub = f"{path}.{key}" if path else str(key)
            if isinstance(value, (dict, list)):
                r, g = ratios_and_goals(value, sub)
                ratios.update(r)
                goals.update(g)
            elif isinstance(value, bool):
                if "goals" in sub.split("."):
                    goals[sub] = value
            elif isinstance(value, (int, float)) and "goals" not in sub.split(".") and _RATIO_KEY.search(sub.lower()):
                ratios[sub] = float(value)
    return ratios, goals


def run_one(name: str, args: list[str], out: Path, limit: float) -> dict:
    """One benchmark's process: exit status, wall seconds, load average before and after."""
    cmd = [sys.executable, str(HERE / f"bench_{name}.py"), *[a.format(out=out) for a in args]]
    load_before = os.getloadavg()[0]
    start = time.perf_counter()
    with open(out / f"{name}.log", "w") as log:
        try:
            rc = subprocess.run(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, timeout=limit).returncode
            status = "ok" if rc == 0 else f"exit {rc}"
        except subprocess.TimeoutExpired:
            status = f"timed out after {limit:g} s"
    return {"command": " ".join(["python", f"benchmarks/bench_{name}.py", *[a.format(out=out) for a in args]]),
            "status": status, "wall_s": time.perf_counter() - start, "load_1min_before": load_before,
            "load_1min_after": os.getloadavg()[0]}


def markdown(rows: dict, command: str, machine: dict) -> str:
    lines = [f"Benchmarks, one run: `{command}` ({machine['cpus']} CPUs, {machine['platform']}; started "
             f"{machine['started_utc']}, load average at start {machine['load_average_start']})", "",
             "| benchmark | status | wall [s] | load 1 min before -> after | ratios | goals met |",
             "|---|---|---|---|---|---|"]
    for name, r in rows.items():
        ratios = "; ".join(f"{k} {v:.3g}" for k, v in r.get("ratios", {}).items()) or "; ".join(r.get("notes", [])) or "-"
        goals = r.get("goals", {})
        met = f"{sum(goals.values())} of {len(goals)}" + (
            f" (not: {', '.join(k for k, v in goals.items() if not v)})" if not all(goals.values()) else "") if goals else "-"
        lines.append(f"| {name} | {r['status']} | {r['wall_s']:.1f} | {r['load_1min_before']:.2f} -> "
                     f"{r['load_1min_after']:.2f} | {ratios.replace('|', '/')} | {met} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / "results" / "run_all")
    ap.add_argument("--only", default=None, help="comma-separated benchmark names (default: all): "
                    + ", ".join(BENCHMARKS))
    ap.add_argument("--full", action="store_true", help="each benchmark's own default settings (long)")
    ap.add_argument("--time-scale", type=float, default=1.0,
                    help="multiplies every benchmark's time limit (the limits fit a quiet machine; loaded, give 4)")
    args = ap.parse_args(argv)
    names = list(BENCHMARKS) if args.only is None else [n.strip() for n in args.only.split(",") if n.strip()]
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        print(f"run_all: --only = {args.only!r}: {', '.join(unknown)} not one of {', '.join(BENCHMARKS)}", file=sys.stderr)
        return 2
    if not args.time_scale > 0:
        print(f"run_all: --time-scale = {args.time_scale!r} is not allowed: a number > 0", file=sys.stderr)
        return 2
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    machine = {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
               "started_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
               "load_average_start": [round(x, 2) for x in os.getloadavg()]}
    rows = {}
    for name in names:
        quick, full, json_name, limit = BENCHMARKS[name]
        row = run_one(name, full if args.full else quick, out, limit * (6 if args.full else 1) * args.time_scale)
        if json_name is not None and (out / json_name).exists() and row["status"] == "ok":
            row["ratios"], row["goals"] = ratios_and_goals(json.loads((out / json_name).read_text()))
            row["json"] = str(out / json_name)
        elif json_name is None:  # no JSON: the printed lines that state a ratio
            row["notes"] = [ln.strip() for ln in (out / f"{name}.log").read_text().splitlines() if re.search(r"\bratio", ln, re.I)][-3:]
        rows[name] = row
        print(f"{name}: {row['status']}, {row['wall_s']:.1f} s, load {row['load_1min_before']:.2f} -> "
              f"{row['load_1min_after']:.2f}", flush=True)
    command = ("python benchmarks/run_all.py" + (" --full" if args.full else "") + (f" --only {args.only}" if args.only else "")
               + (f" --time-scale {args.time_scale:g}" if args.time_scale != 1.0 else ""))
    machine["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    atomic_write_json(out / "summary.json", {"command": command, "machine": machine, "benchmarks": rows}, indent=1)
    atomic_write_text(out / "summary.md", markdown(rows, command, machine))
    print(f"wrote {out / 'summary.md'} and {out / 'summary.json'}")
    return 0 if all(r["status"] == "ok" for r in rows.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
