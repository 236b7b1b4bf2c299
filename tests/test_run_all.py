"""benchmarks/run_all.py: each benchmark as its own process, its ratios and goals gathered into one table."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parent.parent / "benchmarks" / "run_all.py"


@pytest.fixture()
def run_all(monkeypatch, tmp_path):
    spec = importlib.util.spec_from_file_location("run_all_under_test", _PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    bench = tmp_path / "bench"
    bench.mkdir()
    (bench / "bench_good.py").write_text(
        "import json, sys\nfrom pathlib import Path\n"
        "out = Path(sys.argv[sys.argv.index('--out') + 1])\n"
        "(out / 'good.json').write_text(json.dumps({'seconds': {'a': 2.0}, 'ratios': {'peer_over_ours': 12.5},\n"
        "    'speedup_vs_x': {'rti': 300.0}, 'goals': {'ratio_at_least': 100.0, 'met': True, 'fast': False}}))\n"
        "print('done')\n")
    (bench / "bench_bad.py").write_text("raise SystemExit(3)\n")
    (bench / "bench_slow.py").write_text("import time\ntime.sleep(30)\n")
    (bench / "bench_quiet.py").write_text("print('iterations 11'); print('ratio scipy / ours: 4.0x')\n")
    monkeypatch.setattr(mod, "HERE", bench)
    monkeypatch.setattr(mod, "BENCHMARKS", {"good": (["--out", "{out}"], [], "good.json", 60),
                                            "bad": ([], [], "bad.json", 60), "slow": ([], [], None, 1),
                                            "quiet": ([], [], None, 60)})
    return mod


def test_ratios_and_goals_pick_ratio_keys_and_boolean_goals_only(run_all):
    data = {"seconds": {"x": 1.0}, "ratios": {"a_over_b": 3.0, "nested": {"speedup": 2}}, "ratio_x": 5,
            "goals": {"ratio_at_least": 100.0, "met": True, "sub": {"ok": False}}, "flag": True, "iterations": 11}
    ratios, goals = run_all.ratios_and_goals(data)
    assert ratios == {"ratios.a_over_b": 3.0, "ratios.nested.speedup": 2.0, "ratio_x": 5.0}
    assert goals == {"goals.met": True, "goals.sub.ok": False}


def test_every_benchmark_runs_and_failures_are_recorded_not_fatal(run_all, tmp_path):
    out = tmp_path / "out"
    assert run_all.main(["--out", str(out)]) == 1  # one failed, one timed out
    summary = json.loads((out / "summary.json").read_text())
    rows = summary["benchmarks"]
    assert rows["good"]["status"] == "ok" and rows["bad"]["status"] == "exit 3"
    assert rows["slow"]["status"] == "timed out after 1 s" and rows["slow"]["wall_s"] < 20
    assert rows["good"]["ratios"] == {"ratios.peer_over_ours": 12.5, "speedup_vs_x.rti": 300.0}
    assert rows["good"]["goals"] == {"goals.met": True, "goals.fast": False}
    assert rows["quiet"]["notes"] == ["ratio scipy / ours: 4.0x"]  # 'iterations' is no ratio
    assert all(r["load_1min_before"] >= 0 and r["load_1min_after"] >= 0 for r in rows.values())
    table = (out / "summary.md").read_text()
    assert "`python benchmarks/run_all.py`" in table
    assert "| good | ok |" in table and "1 of 2 (not: goals.fast)" in table and "| bad | exit 3 |" in table
    assert (out / "good.log").read_text() == "done\n"


def test_unknown_benchmark_names_are_refused(run_all, tmp_path, capsys):
    assert run_all.main(["--out", str(tmp_path / "o"), "--only", "good,nosuch"]) == 2
    assert "nosuch not one of good, bad, slow, quiet" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_the_listed_benchmarks_exist():
    spec = importlib.util.spec_from_file_location("run_all_listing", _PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    bench = _PATH.parent
    assert sorted(mod.BENCHMARKS) == sorted(p.stem[len("bench_"):] for p in bench.glob("bench_*.py"))
