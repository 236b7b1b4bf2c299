"""Compare two ``report.json`` files number for number, timings and cache keys aside.

    python tools/compare_reports.py BEFORE/report.json AFTER/report.json

Compares every number (and boolean and null) of the two files; ``--all`` also compares strings
(which name files and modules, and so differ between checkouts and layouts); ``--atol X`` accepts
two numbers that differ by at most ``X`` (arithmetic reordered: a scalar step instead of numpy's
BLAS products rounds differently in the last bits), and prints the largest difference. Prints every
differing leaf (dotted path, both values) and exits 1 if there is one. Leaves whose
key names a wall-clock measurement (``seconds``, ``solve_time``, ``*_s`` statistics of solve
times, ``wall``, ``share_over_sample_period``, the solve time over the sample period) or a run's
identity (``key``, ``generated``, ``cached``) are skipped: they differ between any two runs.
"""

from __future__ import annotations

import json
import re
import sys

SKIP = re.compile(r"(seconds|wall|solve_time|solve_ms|^key$|generated|cached|^(median|p95|p99|max|mean|min)_s$|fingerprint"
                  r"|build|^version$|spherectl_version|share_over_sample_period)")


def leaves(value, path=""):
    if isinstance(value, dict):
        for k, v in value.items():
            if SKIP.search(str(k)):
                continue
            yield from leaves(v, f"{path}.{k}" if path else str(k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from leaves(v, f"{path}[{i}]")
    else:
        yield path, value


def main(argv=None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    strings = "--all" in args
    atol = 0.0
    if "--atol" in args:
        i = args.index("--atol")
        atol = float(args[i + 1])
        del args[i:i + 2]
    a_path, b_path = [x for x in args if x != "--all"][:2]

    def load(path):
        return {k: v for k, v in leaves(json.load(open(path))) if strings or not isinstance(v, str)}

    a, b = load(a_path), load(b_path)
    def close(x, y):
        numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (x, y))
        return x == y or (numbers and abs(x - y) <= atol)

    diffs = [(k, a.get(k, "<missing>"), b.get(k, "<missing>")) for k in sorted(set(a) | set(b))
             if not close(a.get(k, "<missing>"), b.get(k, "<missing>"))]
    for k, x, y in diffs:
        print(f"{k}: {x!r} != {y!r}")
    if atol:
        gaps = [abs(a[k] - b[k]) for k in set(a) & set(b) if a[k] != b[k] and close(a[k], b[k])]
        print(f"{len(gaps)} leaves differ by at most --atol {atol:g} (largest {max(gaps, default=0.0):.3g})")
    print(f"{len(a)} leaves compared, {len(diffs)} differ")
    return 1 if diffs else 0


if __name__ == "__main__":
    raise SystemExit(main())
