"""Thesis chapter 5.3: run the five scenarios and compare each measured figure with the thesis.

Run:  python analyses/thesis_chapter5.py --out results/chapter5 [--preset thesis] [--animation]

Writes ``report.md`` and ``report.json`` (every figure with its reference, source, tolerance and
verdict) and, per scenario, a folder with ``summary.json``, the trajectory and plots (and the
animation with ``--animation``). Uses only the public API of spherectl; never blocks.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import spherectl as sc
from spherectl.fileio import atomic_write_json, atomic_write_text
from spherectl.simulation import write_result


def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--preset", default="thesis", help="robot parameter preset (default: thesis)")
    parser.add_argument("--animation", action="store_true", help="also write each scenario's animation")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    base = sc.preset(args.preset)
    report = {"preset": args.preset, "scenarios": []}
    lines = ["# Thesis chapter 5.3, reproduced", "",
             f"Parameters: preset `{args.preset}` with each scenario's changes. Verdict: `met` / `NOT met` "
             "where a tolerance is stated, `compare` where the thesis gives a figure without a tolerance.", ""]
    for name in sc.BUILTIN_SCENARIOS:
        result = sc.run_scenario(name, base)
        write_result(result, args.out / name, animation=args.animation)
        t = result.trajectory
        report["scenarios"].append(result.summary())
        lines += [f"## {name}: {result.scenario.title} (thesis {result.scenario.thesis})", "",
                  f"Run: {t.status} ({t.reason}), {t.t[-1]:.3f} s simulated in {t.metadata['wall_seconds']:.3f} s "
                  f"({t.metadata['evaluation']}).", "",
                  "| figure | measured | unit | reference | source | verdict |", "|---|---|---|---|---|---|"]
        for f in result.figures:
            verdict = "-" if f.reference is None else ("compare" if f.passed is None else ("met" if f.passed else "NOT met"))
            tol = f" (+-{f.relative_tolerance:g} rel.)" if f.relative_tolerance else ""
            lines.append(f"| {f.name} | {_fmt(f.value)} | {f.unit} | {_fmt(f.reference)}{tol} | {f.source} | {verdict} |")
        lines.append("")
    report["all_met"] = all(s["passed"] is not False for s in report["scenarios"])
    atomic_write_json(args.out / "report.json", report, indent=2, default=str)
    atomic_write_text(args.out / "report.md", "\n".join(lines))
    print("\n".join(lines))
    print(f"wrote {args.out / 'report.md'}")
    return report


if __name__ == "__main__":
    main()
