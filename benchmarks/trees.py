"""Helpers of the benchmarks that run a baseline commit beside this tree: the commit exported as a source
tree, and a child process that runs code from one tree and reports JSON.

Why the child runs in the tree's own folder: ``python -c`` puts the working folder first on ``sys.path``,
ahead of ``PYTHONPATH``, so a baseline run started from this checkout's root imported this checkout's
spherectl and a benchmark compared a tree with itself. :func:`run_in_tree` therefore starts the child in
*tree*, and refuses a result whose ``spherectl`` entry (the child prints ``spherectl.__file__`` under it)
lies outside *tree*.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tarfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def export_commit(ref: str, parent: Path) -> Path:
    """The commit *ref* of this repository as a source tree in ``parent / "baseline"`` (``git archive``)."""
    base = Path(parent) / "baseline"
    base.mkdir()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", ref], check=True, capture_output=True)
    (Path(parent) / "baseline.tar").write_bytes(archive.stdout)
    with tarfile.open(Path(parent) / "baseline.tar") as tar:
        tar.extractall(base, filter="tar")
    return base


def run_in_tree(tree: Path, code: str, *args: str, what: str = "the run") -> dict:
    """Run ``python -c code args`` from *tree* (its folder and ``PYTHONPATH``) and return the JSON object of
    the last line it prints, with the load average before and after; exit with the child's error text when
    it fails or imported another tree's spherectl."""
    before = os.getloadavg()
    proc = subprocess.run([sys.executable, "-c", code, *args], env=dict(os.environ, PYTHONPATH=str(tree)),
                          capture_output=True, text=True, cwd=str(tree))
    if proc.returncode != 0:
        raise SystemExit(f"{what} from {tree} failed:\n{proc.stderr[-2000:]}")
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    if not Path(result["spherectl"]).resolve().is_relative_to(Path(tree).resolve()):
        raise SystemExit(f"{what} from {tree} imported {result['spherectl']}")
    return {**result, "load_before": list(before), "load_after": list(os.getloadavg())}
