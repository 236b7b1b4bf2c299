"""docs/guide/notebook.md: its Python blocks run in order, as a notebook would, and give what the
page says (short reprs, Figures, a replay page, the report's records)."""

from __future__ import annotations

import os
import re
from pathlib import Path

GUIDE = Path(__file__).resolve().parent.parent / "docs" / "guide" / "notebook.md"


def test_notebook_guide_runs_and_its_results_are_what_it_says(tmp_path):
    blocks = re.findall(r"```python\n(.*?)```", GUIDE.read_text(), flags=re.S)
    assert len(blocks) >= 5
    namespace: dict = {}
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        for block in blocks:
            exec(compile(block, str(GUIDE), "exec"), namespace)
    finally:
        os.chdir(cwd)
    from matplotlib.figure import Figure

    sweep, trajectory, outcome, report = (namespace[k] for k in ("sweep", "trajectory", "outcome", "report"))
    # the reprs are one short line each, as the page's comments show
    assert repr(sweep) == "SpeedSweep(tilt_mode='locked', speeds='0..2 m/s (21)', modes=6, onset_speeds=[0.072])"
    assert repr(trajectory).startswith("Trajectory(chart='simulation', status='completed', duration_s=6")
    assert repr(outcome) == "ScenarioOutcome(name='cruise_lean', passed=True, runs=1)"
    assert repr(report).startswith("Report(out='nb_report', stages='2 of 2 completed', passed=True")
    assert repr(report.record("mobility")).startswith("StageRecord(name='mobility', status='completed'")
    for obj in (sweep, trajectory, outcome, report, report.record("mobility")):
        assert len(repr(obj)) < 200
        assert obj._repr_html_().startswith("<table>")
    assert isinstance(namespace["fig"], Figure)
    assert (tmp_path / "sweep.png").stat().st_size > 10_000
    page = (tmp_path / "replay.html").read_text()
    assert "Plotly.newPlot" in page and "<script src=" not in page
    assert 'srcdoc="' in namespace["replay"]._repr_html_()
    assert (tmp_path / "nb_report" / "index.html").exists()
