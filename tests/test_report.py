"""Tests of spherectl report: end to end in the quick configuration, the figures against the
individual functions, the stage cache, stage failures, the command line, and the page in
headless Chromium."""

from __future__ import annotations

import base64
import gzip
import json
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

import spherectl as sc
from spherectl.simulation import thesis_checks as checks
from spherectl.cli import main
from spherectl.report import STAGES, ReportSettings, run_report
from spherectl.report import runner
from spherectl.control.verification import run_scenario_named

from .browser_helpers import Browser, chromium, open_page, png_colours, screenshot

QUICK = ReportSettings.quick()


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out
_BY_NAME = {s.name: s for s in STAGES}


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    """The whole report, quick configuration, thesis parameters, then the same run again."""
    out = tmp_path_factory.mktemp("report")
    first = run_report(sc.preset("thesis"), out, QUICK, progress=False)
    second = run_report(sc.preset("thesis"), out, QUICK, progress=False)
    return out, first, second, json.loads((out / "report.json").read_text())


def test_report_writes_a_page_and_json_with_every_stage(quick_report):
    out, first, _, data = quick_report
    assert [r.name for r in first.records] == [s.name for s in STAGES]
    assert first.ran == [s.name for s in STAGES]
    for name in ("model", "mobility", "checks", "scenarios", "sweep", "lqr"):
        assert first.record(name).status == "completed", first.record(name).reason
    page = (out / "index.html").read_text()
    # plotly.js once, inline, from the installed package (its own text names XML namespaces by URL)
    from plotly.offline import get_plotlyjs

    js = get_plotlyjs()
    # packed once (gzip + base64, unpacked by the browser): the installed package's text, byte for byte
    (packed,) = re.findall(r'<script type="application/octet-stream" id="plotlyjs_gz">([^<]+)</script>', page)
    assert gzip.decompress(base64.b64decode(packed)).decode("utf-8") == js and js not in page
    own = page.replace(packed, "")
    assert own.startswith("<!DOCTYPE html>") and "http://" not in own and "https://" not in own
    assert "<script src=" not in own
    # every image of report.json is embedded in the page and written as a file; each replay as its figure
    images = [i for s in data["stages"].values() for i in s.get("images", [])]
    assert len(images) >= 8
    for image in images:
        assert (out / image["file"]).stat().st_size > 1000
        if image["mime"] == _REPLAY:
            figure = json.loads((out / image["file"]).read_text())
            if "replay" in image["name"]:
                assert len(figure["frames"]) >= 10
            assert f'id="fig_{image["file"].split("/")[-1][:-5]}"' in own
            continue
        payload = base64.b64encode((out / image["file"]).read_bytes()).decode()
        assert f"data:{image['mime']};base64,{payload}" in page
    assert {i["name"] for i in images if i["mime"] == _REPLAY} >= {"replay_cruise_lean", "replay_heading_step"}
    assert any(i["mime"] == "image/gif" for i in images)  # the closed-loop nutation animation
    summary = data["summary"]
    assert set(summary["onsets"]) == {"locked", "passive", "servo"}
    assert summary["controllers"]["lqr"]["stabilised_speed_range_m_s"][0] == 0.0
    assert summary["all_passed"] == first.passed
    for c in summary["criteria"]:
        assert c["passed"] in (True, False, None)


def test_report_figures_agree_with_the_individual_functions(quick_report):
    _, _, _, data = quick_report
    params = sc.preset("thesis")
    stages = data["stages"]
    # model and mobility
    assert stages["model"]["data"]["derived"]["total_mass_kg"] == params.total_mass
    assert stages["mobility"]["data"]["limits"] == pytest.approx(sc.mobility_limits(params).to_dict(), rel=1e-15)
    # thesis checks: the same functions as spherectl check (these two run identically in both modes)
    by_check = {c["name"]: c for c in stages["checks"]["data"]["checks"]}
    for fn in (checks.pendulum_period, checks.small_oscillations):
        direct = fn(params)
        assert by_check[direct.name]["passed"] == direct.passed
        assert _flat(by_check[direct.name]["figures"]) == pytest.approx(_flat(direct.figures), rel=1e-9, abs=1e-15)
    # eigenvalue sweeps: onset speeds per tilt mode
    start, stop, n = QUICK.sweep_speeds
    speeds = np.linspace(start, stop, n)
    for mode, gains in (("locked", {}), ("passive", {}), ("servo", {"servo_kp": 20.0, "servo_kd": 1.0})):
        sweep = sc.speed_sweep(params, speeds, mode, **gains)
        entry = stages["sweep"]["data"]["tilt_modes"][mode]
        assert entry["onset_speeds"] == pytest.approx(sweep.onset_speeds, abs=1e-12)
        assert data["summary"]["onsets"][mode]["speed"] == pytest.approx(sweep.onsets[0].speed, abs=1e-12)
        assert data["summary"]["onsets"][mode]["label"] == sweep.onsets[0].label
    # LQR: the frozen-speed checks and the nonlinear closed loop of the same design
    schedule = sc.design_schedule(params, QUICK.lqr_design)
    lqr = stages["lqr"]["data"]
    assert [c["max_real_continuous"] for c in lqr["frozen_stability"]] == pytest.approx(
        [c.max_real_continuous for c in schedule.stability()], rel=1e-9)
    model = sc.build_model(sc.ModelSpec(chart="simulation", drive="torque", tilt="torque"))
    outcome = run_scenario_named("cruise_lean", sc.ScheduledLqr(schedule.table(), model), params)
    reported = next(s for s in lqr["verification"]["scenarios"] if s["name"] == "cruise_lean")
    assert reported["passed"] == outcome.passed
    assert reported["metrics"]["peak_lean_deg"] == pytest.approx(outcome.metrics["peak_lean_deg"], rel=1e-9)
    assert reported["metrics"]["lean_settling_time_s"] == pytest.approx(outcome.metrics["lean_settling_time_s"],
                                                                        rel=1e-9)


def test_report_second_run_reuses_every_finished_stage(quick_report):
    _, first, second, data = quick_report
    finished = [r.name for r in first.records if r.status == "completed"]
    assert second.reused == finished
    assert second.ran == [r.name for r in first.records if r.status != "completed"]  # failed ones are retried
    assert data["run"]["reused"] == finished
    for a, b in zip(first.records, second.records):
        if a.status == "completed":
            assert b.cached and b.key == a.key and b.seconds == pytest.approx(a.seconds)
            assert b.output.criteria == a.output.criteria
            assert [i.data for i in b.output.images] == [i.data for i in a.output.images]


def test_report_cache_reruns_only_the_affected_stages(tmp_path):
    stages = [_BY_NAME[n] for n in ("model", "mobility", "sweep")]
    params = sc.preset("thesis")
    first = run_report(params, tmp_path, QUICK, progress=False, stages=stages)
    assert first.ran == ["model", "mobility", "sweep"]
    # a damper is not read by the mobility limits: everything else reruns
    damped = run_report(params.replace(spin_damping=5.0), tmp_path, QUICK, progress=False, stages=stages,
                        force=True)  # another robot into the same folder: on purpose
    assert damped.ran == ["model", "sweep"] and damped.reused == ["mobility"]
    # a setting of the sweep only: the sweep reruns
    finer = ReportSettings.quick(sweep_speeds=(0.0, 10.0, 41))
    changed = run_report(params.replace(spin_damping=5.0), tmp_path, finer, progress=False, stages=stages)
    assert changed.ran == ["sweep"] and changed.reused == ["model", "mobility"]
    assert changed.record("sweep").output.data["speeds_m_s"] == [0.0, 10.0, 41]
    # fresh recomputes everything
    fresh = run_report(params.replace(spin_damping=5.0), tmp_path, finer, progress=False, stages=stages, fresh=True)
    assert fresh.ran == ["model", "mobility", "sweep"]


def test_a_failed_stage_is_shown_and_the_others_still_run(tmp_path):
    # sweep speeds past the largest speed of straight rolling (294 m/s): the sweep stage fails
    settings = ReportSettings.quick(sweep_speeds=(0.0, 400.0, 5))
    stages = [_BY_NAME[n] for n in ("model", "sweep", "mobility")]
    report = run_report(sc.preset("thesis"), tmp_path, settings, progress=False, stages=stages)
    assert [r.status for r in report.records] == ["completed", "failed", "completed"]
    reason = report.record("sweep").reason
    assert "SteadyMotionError" in reason and "m/s" in reason
    assert not report.passed
    page = (tmp_path / "index.html").read_text()
    assert "stage failed: SteadyMotionError" in page
    data = json.loads((tmp_path / "report.json").read_text())
    assert data["stages"]["sweep"]["status"] == "failed" and data["stages"]["mobility"]["status"] == "completed"
    assert data["summary"]["all_passed"] is False and "onsets" not in data["summary"]
    # a failed stage is never reused: the next run retries it
    again = run_report(sc.preset("thesis"), tmp_path, settings, progress=False, stages=stages)
    assert again.ran == ["sweep"]


def test_stages_on_a_pool_by_default_with_two_idle_cores_and_here_otherwise(tmp_path, monkeypatch):
    """By default the uncached stages go to a pool of one worker per idle core (at most one per core and
    one per stage); with one core, one stage to compute, a busy machine or workers=1 no pool is started
    at all: the stages run here, in turn. Both give the same numbers."""
    stages = [_BY_NAME[n] for n in ("model", "mobility")]
    params = sc.preset("thesis")
    started = []
    real = runner.make_backend

    def counting(*args, **kwargs):
        started.append(kwargs["workers"])
        return real(*args, **kwargs)

    monkeypatch.setattr(runner, "make_backend", counting)
    monkeypatch.setattr(runner, "default_workers", lambda: 2)
    monkeypatch.setattr(runner, "idle_cores", lambda: 1.9)
    pool = run_report(params, tmp_path / "pool", QUICK, progress=False, stages=stages)
    assert started == [2]
    monkeypatch.setattr(runner, "default_workers", lambda: 16)
    monkeypatch.setattr(runner, "idle_cores", lambda: 15.0)
    run_report(params, tmp_path / "pool", QUICK, progress=False, stages=stages, fresh=True)
    assert started == [2, 2]  # never more workers than stages to compute
    assert runner.auto_workers(8) == 8 and runner.auto_workers(20) == 15  # one per stage, one per idle core
    monkeypatch.setattr(runner, "idle_cores", lambda: None)  # no /proc/stat: one per core
    assert runner.auto_workers(20) == 16

    def no_pool(*args, **kwargs):
        raise AssertionError(f"a backend was started: {args} {kwargs}")

    monkeypatch.setattr(runner, "make_backend", no_pool)
    serial = run_report(params, tmp_path / "serial", QUICK, progress=False, stages=stages, workers=1)
    one = run_report(params, tmp_path / "one", QUICK, progress=False, stages=stages[:1])  # one stage to compute
    monkeypatch.setattr(runner, "idle_cores", lambda: 1.2)  # 16 cores, others keep all but about one busy
    busy = run_report(params, tmp_path / "busy", QUICK, progress=False, stages=stages)
    monkeypatch.setattr(runner, "default_workers", lambda: 1)
    monkeypatch.setattr(runner, "idle_cores", lambda: 2.0)
    single_core = run_report(params, tmp_path / "core", QUICK, progress=False, stages=stages)
    assert serial.ran == pool.ran == single_core.ran == busy.ran == ["model", "mobility"] and one.ran == ["model"]
    for name in ("model", "mobility"):
        a, b = serial.record(name).output, pool.record(name).output
        assert _flat(a.data) == _flat(b.data) and a.criteria == b.criteria
    assert serial.record("mobility").output.data["limits"]["max_step"] > 0.0
    with pytest.raises(sc.ParameterError, match=r"workers = 0 is not allowed"):
        run_report(params, tmp_path / "bad", QUICK, progress=False, stages=stages, workers=0)


def test_idle_cores_measures_the_machine():
    """The idle cores of /proc/stat: between none and all, and fewer while this process keeps one busy."""
    import threading

    idle = runner.idle_cores(0.2)
    assert idle is None or 0.0 <= idle <= os.cpu_count() + 1e-9
    if idle is None:
        return
    stop = time.monotonic() + 0.6
    spin = threading.Thread(target=lambda: [None for _ in iter(lambda: time.monotonic() < stop, False)])
    spin.start()
    busy = runner.idle_cores(0.3)
    spin.join()
    assert busy <= os.cpu_count() - 0.5  # the spinning thread holds about one core


def test_report_settings_errors():
    with pytest.raises(sc.ParameterError, match=r"sweep_speeds = \(5, 1, 3\) is not allowed"):
        ReportSettings(sweep_speeds=(5, 1, 3))
    with pytest.raises(sc.ParameterError, match=r"scenarios \['loop'\] are not verification scenarios"):
        ReportSettings(scenarios=("loop",))
    with pytest.raises(sc.ParameterError, match=r"nmpc_scenarios \['cruise'\] are not verification scenarios"):
        ReportSettings(nmpc_scenarios=["cruise"])
    with pytest.raises(sc.ParameterError, match=r"nmpc_scenarios = 'cruise_lean' is not allowed: give a list"):
        ReportSettings(nmpc_scenarios="cruise_lean")
    # the nonlinear MPC's scenarios and design file are part of the mpc stage's cache key, and only of it
    plain, other = ReportSettings(), ReportSettings(nmpc_scenarios=("heading_step",))
    assert plain.for_stage("mpc") != other.for_stage("mpc") and plain.for_stage("lqr") == other.for_stage("lqr")
    assert "nmpc_track.toml" in plain.for_stage("mpc")["design_files"]
    with pytest.raises(sc.ParameterError, match=r"checks = 'all' is not one of"):
        ReportSettings(checks="all")
    with pytest.raises(sc.ParameterError, match="does not exist"):
        ReportSettings(lqr_design="no/such/design.toml")


def test_report_command(quick_report, capsys):
    out, first, _, _ = quick_report
    rc = main(["report", "--quick", "--quiet", "--out", str(out)])
    text = capsys.readouterr().out
    completed = all(r.status == "completed" for r in first.records)
    assert rc == (0 if completed else 1)
    assert main(["report", "--quick", "--quiet", "--strict", "--out", str(out)]) == (0 if first.passed else 1)
    capsys.readouterr()
    finished = sum(r.status == "completed" for r in first.records)
    assert f"{len(STAGES) - finished} stage(s) computed, {finished} reused" in text
    assert "[PASS] sweep" in text or "[FAIL] sweep" in text
    assert main(["report", "--quick", "--out", str(out), "--sweep-speeds", "5:1:3"]) == 2
    assert "--sweep-speeds '5:1:3': STOP must be a finite number greater than START" in capsys.readouterr().err
    assert main(["report", "--out", str(out), "--set", "pendulum_mass=-1"]) == 2
    assert "pendulum_mass" in capsys.readouterr().err


# ---------------------------------------------------------------------- the page in a browser
_REPLAY = "application/vnd.plotly.v1+json"


@pytest.mark.skipif(chromium() is None, reason="chromium is not installed (apt-get install chromium; .ci/run does)")
def test_page_renders_in_headless_chromium(quick_report):
    out, _, _, data = quick_report
    browser = Browser(chromium())
    try:
        session = open_page(browser, out / "index.html")
        state = browser.evaluate(session, """JSON.stringify({
            images: Array.from(document.images).filter(i => !i.alt.startsWith('key plot'))
                .map(i => [i.complete, i.naturalWidth, i.naturalHeight, i.alt]),
            key_plot: Array.from(document.images).filter(i => i.alt.startsWith('key plot')).length,
            answers: document.querySelector('#summary + table').innerText,
            tables: document.querySelectorAll('table').length,
            rows: document.querySelectorAll('tr').length,
            plots: document.querySelectorAll('.plotly-graph-div').length,
            drawn: Array.from(document.querySelectorAll('.plotly-graph-div')).filter(d => d.dataset.ready === '1'
                && d.querySelector('.main-svg')).length,
            hover: Array.from(document.querySelectorAll('.plotly-graph-div')).filter(d => d.id.includes('eigenvalues'))
                .map(d => d.data.map(t => (t.text || [''])[0]).join(' | ')).join(' || '),
            title: document.title, h2: Array.from(document.querySelectorAll('h2')).map(h => h.id)})""")
        replays = browser.evaluate(session, _REPLAY_STATE)
        # press the 2x play button of the first replay (a real mouse click) and let it run
        first = replays[0]["id"]
        x, y = browser.evaluate(session, f"""(() => {{const gd = document.getElementById('{first}');
            gd.scrollIntoView(); const b = gd.querySelectorAll('.updatemenu-button')[3].getBoundingClientRect();
            return [b.x + b.width / 2, b.y + b.height / 2];}})()""")
        for kind in ("mousePressed", "mouseReleased"):
            browser.call("Input.dispatchMouseEvent", {"type": kind, "x": x, "y": y, "button": "left", "clickCount": 1},
                         session=session)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            after = browser.evaluate(session, _REPLAY_STATE)
            if after[0]["active"] >= 2:
                break
            time.sleep(0.5)
        rect = browser.evaluate(session, f"""(() => {{const b = document.getElementById('{first}')
            .querySelector('.gl-container canvas').getBoundingClientRect();
            return {{x: b.x + window.scrollX, y: b.y + window.scrollY, width: b.width, height: b.height}};}})()""")
        scene = screenshot(browser, session, rect)
        shot = screenshot(browser, session)
    finally:
        browser.close()
    (out / "screenshot.png").write_bytes(shot)
    page = json.loads(state)
    n_images = sum(1 for s in data["stages"].values() for i in s.get("images", []) if i["mime"] != _REPLAY)
    n_replays = sum(1 for s in data["stages"].values() for i in s.get("images", [])
                    if i["mime"] == _REPLAY and "replay" in i["name"])
    assert len(page["images"]) == n_images
    broken = [alt for complete, width, height, alt in page["images"] if not (complete and width > 0 and height > 0)]
    assert not broken, f"images that did not load: {broken}"
    assert page["tables"] >= 10 and page["rows"] >= 60
    assert page["h2"] == ["summary"] + [s.name for s in STAGES]
    assert page["key_plot"] == 1
    # interactive plots: every plotly figure of report.json, the LQR/MPC overlays and the solve times, drawn
    n_plotly = sum(1 for s in data["stages"].values() for i in s.get("images", []) if i["mime"] == _REPLAY)
    n_overlays = len(data["stages"]["lqr"]["data"]["series"]) + ("solve_time_histograms" in data["stages"]["mpc"].get(
        "data", {}))
    assert page["plots"] == page["drawn"] == n_plotly + n_overlays
    assert "damping ratio" in page["hover"] and "frequency" in page["hover"] and "rad/s" in page["hover"]
    for question in ("pendulum period", "energy drift", "small oscillations", "errata", "nutation onset speed",
                     "gain-scheduled LQR", "steepest incline", "linear MPC"):
        assert question in page["answers"], question
    # every replay drew into a WebGL canvas; playing advanced the time and moved the shell
    assert n_replays >= 2 and len(replays) == n_replays
    for r in replays:
        assert r["webgl"] and r["width"] > 300 and r["height"] > 200 and r["frames"] >= 10, r
        assert r["active"] == 0
    assert after[0]["active"] >= 2, f"pressing play did not advance the replay: {after[0]}"
    assert after[0]["shell_x0"] != replays[0]["shell_x0"]
    colours = png_colours(scene)
    assert colours["distinct"] > 50 and colours["non_white_share"] > 0.01, colours  # the scene, not a blank canvas
    assert not browser.errors(), f"script or load errors in the page: {browser.errors()}"
    remote = [u for u in browser.requests() if not u.startswith(("file:", "data:", "blob:"))]
    assert not remote, f"the page made network requests: {remote}"
    assert shot.startswith(b"\x89PNG") and len(shot) > 20000


_REPLAY_STATE = """Array.from(document.querySelectorAll('figure.interactive .plotly-graph-div'))
    .filter(gd => gd._fullLayout.sliders && gd._fullLayout.sliders.length).map(gd => {
    const c = gd.querySelector('.gl-container canvas');
    const gl = c && (c.getContext('webgl2') || c.getContext('webgl'));
    return {id: gd.id, webgl: !!gl, width: c ? c.clientWidth : 0, height: c ? c.clientHeight : 0,
            frames: gd._transitionData._frames.length, active: gd._fullLayout.sliders[0].active,
            shell_x0: gd.data[1].x[0]};
})"""


def test_report_killed_at_a_stage_and_rerun_gives_equal_numbers(quick_report, tmp_path):
    """SIGKILL ``spherectl report --quick`` in the middle, rerun it: report.json's numbers equal those of the
    uninterrupted run (tools/compare_reports.py's leaves), and no temporary file or lock is left.

    To stay cheap it starts from the uninterrupted run's folder with the ``checks`` and ``scenarios``
    stages' caches removed and is killed halfway through the time the uninterrupted run spent on
    ``checks`` (wherever that falls, the rerun must give the same numbers)."""
    import signal
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
    import compare_reports

    source, first, _, reference = quick_report
    delay = 1.5 + 0.5 * first.record("checks").seconds  # the command's start-up, then halfway into checks
    out = tmp_path / "killed"
    shutil.copytree(source, out)
    for name in ("checks", "scenarios", "report"):
        for path in (out / "cache" / f"{name}.json", out / f"{name}.json"):
            path.unlink(missing_ok=True)
    argv = [sys.executable, "-m", "spherectl.cli", "report", "--quick", "--out", str(out), "--quiet"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        time.sleep(delay)
        assert proc.poll() is None, f"the report ended before it was killed: {proc.stderr.read().decode()[-300:]}"
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert not (out / "report.json").exists()
    rerun = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert rerun.returncode in (0, 1), rerun.stderr
    assert "reused" in rerun.stdout, rerun.stdout
    again = json.loads((out / "report.json").read_text())
    a = dict(x for x in compare_reports.leaves(reference) if not isinstance(x[1], str))
    b = dict(x for x in compare_reports.leaves(again) if not isinstance(x[1], str))
    assert a.keys() == b.keys()
    assert [(k, a[k], b[k]) for k in a if a[k] != b[k]] == []
    assert not [p.name for p in out.rglob("*") if ".tmp" in p.name or p.name == ".lock"]
