"""spherectl.progress: tqdm bars on a terminal, plain lines in a log (and the 5 KB budget of a report's log)."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest
from tqdm import tqdm

from spherectl import progress
from spherectl.progress import LineProgress, progress_bar, progress_iter, progress_mode

SPHERECTL = Path(sys.executable).with_name("spherectl")


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class _Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock(monkeypatch):
    c = _Clock()
    monkeypatch.setattr(progress.time, "monotonic", c)
    return c


def test_report_log_without_a_terminal_stays_under_5_kb(tmp_path):
    """``spherectl report --quick`` with stderr a file: every stage fresh, one plain line per step
    (no carriage-return redraws), and the whole progress log under 5 KB (tqdm wrote 7.6 KB there)."""
    env = {k: v for k, v in os.environ.items() if k != "SPHERECTL_PROGRESS"}
    log = tmp_path / "log"
    with open(log, "w") as err:
        result = subprocess.run([str(SPHERECTL), "report", "--out", str(tmp_path / "report"), "--quick", "--fresh"],
                                stdout=subprocess.PIPE, stderr=err, text=True, env=env, timeout=900)
    assert result.returncode in (0, 1), result.stdout[-2000:]
    text = log.read_text()
    assert len(text.encode()) < 5000, len(text.encode())
    assert "\r" not in text and "\x1b" not in text
    lines = text.splitlines()
    for stage in ("model", "mobility", "checks", "scenarios", "sweep", "lqr", "mpc"):
        done = [line for line in lines if line.startswith(stage) and ": done " in line]
        assert len(done) == 1, (stage, lines)
    assert any(line.startswith("lqr") and line.endswith("step design") for line in lines)
    assert len(lines) < 40


def test_a_terminal_gets_a_tqdm_bar_a_file_gets_lines(monkeypatch):
    monkeypatch.delenv("SPHERECTL_PROGRESS", raising=False)
    bar = progress_bar(3, desc="x", stream=_Terminal())
    assert isinstance(bar, tqdm)
    bar.close()
    assert isinstance(progress_bar(3, desc="x", stream=io.StringIO()), LineProgress)
    assert progress_mode(io.StringIO()) == "lines" and progress_mode(_Terminal()) == "bar"
    monkeypatch.setenv("SPHERECTL_PROGRESS", "lines")
    assert isinstance(progress_bar(3, stream=_Terminal()), LineProgress)
    monkeypatch.setenv("SPHERECTL_PROGRESS", "bar")
    assert progress_mode(io.StringIO()) == "bar"
    monkeypatch.setenv("SPHERECTL_PROGRESS", "none")
    out = io.StringIO()
    bar = progress_bar(2, desc="quiet", stream=out)
    bar.set_postfix_str("a")
    bar.update()
    bar.close()
    assert out.getvalue() == ""


def test_named_steps_each_write_one_line_and_close_writes_the_last(clock):
    out = io.StringIO()
    bar = LineProgress(3, desc="lqr", unit="step", stream=out)
    for name in ("design", "stability", "verification"):
        bar.set_postfix_str(name)
        clock.now += 2.0
        bar.update(1)
    bar.set_postfix_str("criteria failed")
    bar.close()
    bar.close()  # once only
    assert out.getvalue().splitlines() == ["lqr: 1/3 step design", "lqr: 2/3 step stability",
                                           "lqr: done 3/3 step in 6.0 s (criteria failed)"]


def test_unnamed_progress_writes_at_most_one_line_per_interval(clock):
    out = io.StringIO()
    bar = LineProgress(1000, desc="study", unit="sample", stream=out, interval=30.0)
    for _ in range(999):
        clock.now += 0.125  # 124.9 s of samples
        bar.update(1)
    bar.close()
    assert out.getvalue().splitlines() == ["study: 240/1000 sample", "study: 480/1000 sample", "study: 720/1000 sample",
                                           "study: 960/1000 sample", "study: done 999/1000 sample in 124.9 s"]


def test_short_runs_under_the_delay_write_nothing(clock):
    out = io.StringIO()
    bar = LineProgress(2.0, desc="simulate", unit="s simulated", stream=out, delay=2.0, interval=0.0)
    clock.now += 1.0
    bar.update(2.0)
    bar.close()
    assert out.getvalue() == ""


def test_progress_iter_yields_every_item_and_counts_them(clock):
    out = io.StringIO()
    items = list(progress_iter(["a", "b", "c"], desc="checks", unit="check", stream=out))
    assert items == ["a", "b", "c"]
    assert out.getvalue().splitlines() == ["checks: done 3/3 check in 0.0 s"]


def test_resumed_study_counts_from_its_initial(clock, monkeypatch):
    monkeypatch.delenv("SPHERECTL_PROGRESS", raising=False)
    out = io.StringIO()
    bar = progress_bar(10, desc="study", unit="sample", stream=out, initial=7)
    bar.update(3)
    bar.close()
    assert out.getvalue().splitlines() == ["study: done 10/10 sample in 0.0 s"]
