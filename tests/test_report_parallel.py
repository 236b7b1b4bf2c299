"""The verification scenarios of the report's LQR and MPC stages on the process pool (issue 19, item 1):
the same outcomes, in the same order, as run in turn; opt-in; bad worker counts refused; the stages on
the pool longest first."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

import spherectl as sc
from spherectl.cli import main
from spherectl.control.lqr_config import load_lqr_config
from spherectl.control.mpc.design import design_mpc, load_mpc_config
from spherectl.control.output_feedback import verify_output_feedback
from spherectl.control.schedule import design_schedule
from spherectl.control.scheduled_lqr import ScheduledLqr
from spherectl.model.sphere import simulation_model
from spherectl.report import STAGES, ReportSettings, run_report, runner
from spherectl.report import estimation, jobs
from spherectl.report.records import Stage
from spherectl.report.settings import DEFAULT_MPC_DESIGN


class _Steps:
    """A progress handle that records its steps."""

    def __init__(self, scenario_workers: int):
        self.scenario_workers, self.steps = scenario_workers, []

    def total(self, n):
        pass

    def step(self, text=""):
        self.steps.append(text)


def _same_outcomes(a, b):
    assert [o.name for o in a] == [o.name for o in b]
    for oa, ob in zip(a, b):
        assert oa.passed == ob.passed and oa.criterion == ob.criterion
        assert oa.trajectories.keys() == ob.trajectories.keys()
        for label, ta in oa.trajectories.items():
            tb = ob.trajectories[label]
            assert np.array_equal(ta.t, tb.t)
            assert ta.signals.keys() == tb.signals.keys()
            for key in ta.signals:
                assert np.array_equal(ta.signals[key], tb.signals[key], equal_nan=True), (oa.name, label, key)


def test_lqr_scenarios_on_the_pool_equal_the_scenarios_in_turn(monkeypatch):
    """Two workers give every trajectory bit for bit as the run in turn (each scenario starts from
    the controller's reset, whatever ran before it on the same object), in the order asked for, with
    one progress step per scenario; one worker starts no pool."""
    params = sc.preset()
    controller = ScheduledLqr(design_schedule(params, ReportSettings().lqr_design).table(), simulation_model())
    names = ["heading_step", "cruise_lean", "push"]  # not the order they finish in on a pool
    pooled = _Steps(2)
    on_pool = jobs.run_scenarios(controller, params, names, pooled)

    def no_pool(*args, **kwargs):
        raise AssertionError(f"a backend was started: {args} {kwargs}")

    monkeypatch.setattr(jobs, "make_backend", no_pool)
    serial = _Steps(1)
    in_turn = jobs.run_scenarios(controller, params, names, serial)
    assert serial.steps == names and sorted(pooled.steps) == sorted(names)
    _same_outcomes([o for o, _, _ in in_turn], [o for o, _, _ in on_pool])
    assert all(stats is None and hist is None for _, stats, hist in on_pool)  # the LQR keeps no solve log
    # and a fresh controller in turn agrees too: the shared object carries nothing from one scenario to the next
    fresh = ScheduledLqr(design_schedule(params, ReportSettings().lqr_design).table(), simulation_model())
    _same_outcomes([o for o, _, _ in in_turn[1:2]],
                   [o for o, _, _ in jobs.run_scenarios(fresh, params, ["cruise_lean"], _Steps(1))])


def test_mpc_scenarios_on_the_pool_return_their_solve_logs():
    """The MPC's scenarios on two workers: the same trajectories and the same solver step counts and
    fallbacks (the solve times differ: wall clock) as in turn, each scenario's own log."""
    params = sc.preset()
    _, mpc = design_mpc(params, load_mpc_config(DEFAULT_MPC_DESIGN))
    names = ["push", "cruise_lean"]
    on_pool = jobs.run_scenarios(mpc, params, names, _Steps(2))
    in_turn = jobs.run_scenarios(mpc, params, names, _Steps(1))
    _same_outcomes([o for o, _, _ in in_turn], [o for o, _, _ in on_pool])
    for (oa, sa, ha), (_, sb, hb) in zip(in_turn, on_pool):
        steps = sum(len(t.t) for t in oa.trajectories.values())
        assert sa["steps"] == sb["steps"] > 0 and sa["fallbacks"] == sb["fallbacks"]
        assert sa["steps"] <= steps  # one solve per controller sample, fewer than the output samples
        assert sum(ha["counts"]) == sum(hb["counts"]) == sa["steps"]
    assert in_turn[0][1]["steps"] != in_turn[1][1]["steps"]  # each scenario's own log, not a shared one


def test_scenario_workers_refused_when_not_a_positive_integer(tmp_path, capsys):
    with pytest.raises(sc.ParameterError, match=r"scenario_workers = 0 is not allowed: an integer >= 1"):
        run_report(sc.preset(), tmp_path / "bad", ReportSettings.quick(), progress=False, scenario_workers=0)
    with pytest.raises(sc.ParameterError, match=r"scenario_workers = True is not allowed"):
        run_report(sc.preset(), tmp_path / "bad", ReportSettings.quick(), progress=False, scenario_workers=True)
    assert main(["report", "--quick", "--out", str(tmp_path / "cli"), "--scenario-workers", "0"]) == 2
    assert "--scenario-workers = 0 is not allowed: an integer >= 1" in capsys.readouterr().err


def _no_stage(params, settings, progress):
    raise RuntimeError("not computed in this test")  # recorded as failed: the page and summary need no data


class _RecordingBackend:
    """An in-process backend that records the order the stages are handed to it in."""

    order: list = []

    def __init__(self, name, workers, window):
        self.workers = workers

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def map_unordered(self, function, items):
        for item in items:
            _RecordingBackend.order.append(item.stage.name)
            yield item, function(item), None


def test_the_pool_takes_the_longest_stages_first(tmp_path, monkeypatch):
    """On the pool the stages go longest first (longest-processing-time order), by the measured stage
    times of runner._EXPECTED_SECONDS: every stage of STAGES has one, so none (as the estimation stage
    once did: 133.6 s instead of about 95 s with --workers 2) waits at the end alone."""
    assert set(runner._EXPECTED_SECONDS) == {s.name for s in STAGES}
    fakes = [Stage(s.name, s.title, s.params_used, _no_stage) for s in STAGES]
    monkeypatch.setattr(runner, "make_backend", _RecordingBackend)
    _RecordingBackend.order = []
    report = run_report(sc.preset(), tmp_path, ReportSettings.quick(), progress=False, stages=fakes, workers=2)
    assert report.ran == [s.name for s in STAGES]  # the records in the stages' order, whatever order they ran in
    assert {r.status for r in report.records} == {"failed"}
    order = _RecordingBackend.order
    assert order[:3] == ["estimation", "mpc", "lqr"] and order[-1] == "model"
    assert order == sorted(order, key=lambda n: -runner._EXPECTED_SECONDS[n])


def test_the_runs_memo_reuses_a_scenario_only_for_the_same_controller_and_parameters(monkeypatch):
    """Two stages of one run with controllers of the same gains (the estimation stage's full-state runs
    and the LQR stage's): the second takes the first's outcomes from the memo and runs nothing; other
    gains, other parameters or an MPC (its solve log is measured) are run."""
    params = sc.preset()
    design = ReportSettings().lqr_design
    first = ScheduledLqr(design_schedule(params, design).table(), simulation_model())
    memo, names = {}, ["heading_step"]
    progress = _Steps(1)
    progress.memo = memo
    ran = jobs.run_scenarios(first, params, names, progress)
    assert len(memo) == 1 and progress.steps == names
    again = ScheduledLqr(design_schedule(params, design).table(), simulation_model())  # built afresh, same gains

    def must_not_run(item):
        raise AssertionError(f"run again: {item[0]}")

    monkeypatch.setattr(jobs, "_scenario_job", must_not_run)
    reused = jobs.run_scenarios(again, params, names, progress)
    assert reused[0][0] is ran[0][0] and progress.steps[-1].startswith("heading_step (the same run")
    weights = {**design.weights, "allowed_input": {"drive_torque": 2.0, "tilt_torque": 5.0}}
    other = ScheduledLqr(design_schedule(params, dataclasses.replace(design, weights=weights)).table(),
                         simulation_model())
    for controller, p in ((other, params), (again, params.replace(pendulum_mass=12.0))):
        assert jobs.scenario_key("heading_step", controller, p) not in memo
        with pytest.raises(AssertionError, match="run again: heading_step"):
            jobs.run_scenarios(controller, p, names, progress)
    _, mpc = design_mpc(params, load_mpc_config(DEFAULT_MPC_DESIGN))
    assert jobs.scenario_key("heading_step", mpc, params) is None


def test_the_estimation_stage_runs_equal_verify_output_feedback():
    """The estimation stage runs each scenario with the estimator in the loop on a fresh loop (seed 0)
    instead of verify_output_feedback's one loop reset between scenarios, and draws its figure from
    that run of cruise_lean instead of one more: the same outcomes and the same filter consistency."""
    params = sc.preset()
    config = load_lqr_config(estimation.DEFAULT_IMU_DESIGN)
    controller = ScheduledLqr(design_schedule(params, config).table(), simulation_model())
    names = ["heading_step", "cruise_lean"]  # cruise_lean second: on verify's loop after another run
    report = verify_output_feedback(controller, params, config.estimator, scenarios=names, speeds=config.speeds)
    runs = jobs.run_jobs(estimation._output_feedback_job,
                         [(n, controller, params, config.estimator, tuple(config.speeds), 0) for n in names],
                         names, _Steps(1))
    _same_outcomes(report.output, [o for o, _, _ in runs])
    for name, (_, consistency, record) in zip(names, runs):
        assert consistency == report.consistency[name] and consistency["mean_nees_per_state"] > 0
    t = runs[1][2]["t"]
    assert t[0] == 0.0 and abs(t[-1] - 10.0) < 0.01 and runs[1][2]["error"].shape == runs[1][2]["sigma"].shape


def test_stages_on_the_pool_show_their_steps(tmp_path, monkeypatch, capsys):
    """With progress shown, each stage computed on the pool counts its own steps on its line as it does
    in turn (the workers send them to the command); without progress nothing is relayed or written."""
    monkeypatch.setenv("SPHERECTL_PROGRESS", "lines")
    chosen = [s for s in STAGES if s.name in ("model", "mobility")]
    report = run_report(sc.preset(), tmp_path / "shown", ReportSettings.quick(), stages=chosen, workers=2)
    assert [r.status for r in report.records] == ["completed", "completed"]
    err = capsys.readouterr().err
    assert "mobility  mobility limits (thesis 2.6): 1/2 step figure 2-18" in err, err
    assert re.search(r"mobility  mobility limits \(thesis 2\.6\): done 2/2 step in [0-9.]+ s \(computed in", err), err
    assert re.search(r"model     model summary: parameters and derived quantities: done 1/1 step", err), err
    run_report(sc.preset(), tmp_path / "quiet", ReportSettings.quick(), stages=chosen, workers=2, progress=False)
    assert capsys.readouterr().err == ""


def test_the_shared_memo_claims_each_key_once_and_hands_over_released_or_orphaned_keys(tmp_path):
    """SharedMemo (the memo of the stages on the pool): one claim per key, the outcome read back equal,
    wait() returns it; a released claim or a claim of a process that is gone gives None (the waiter
    runs it itself) instead of waiting for ever."""
    import subprocess
    import sys
    memo = jobs.SharedMemo(tmp_path, poll=0.01)
    assert "a" not in memo and memo.claim("a") and not memo.claim("a")
    memo["a"] = ({"x": np.arange(3.0)}, None, None)
    assert "a" in memo and np.array_equal(memo.wait("a")[0]["x"], [0.0, 1.0, 2.0])
    assert memo.claim("b")
    memo.release("b")
    assert memo.wait("b") is None
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (tmp_path / "c.claim").write_text(gone.stdout.strip())
    assert not memo.claim("c") and memo.wait("c") is None
    with pytest.raises(KeyError):
        memo["c"]


def test_a_scenario_claimed_by_another_stage_is_waited_for_not_run_again(tmp_path, monkeypatch):
    """run_scenarios on a SharedMemo: a key another (live) process has claimed is taken from its outcome
    once it is written (here by a thread, late), after this stage's own runs; nothing is run twice."""
    import threading
    params = sc.preset()
    controller = ScheduledLqr(design_schedule(params, ReportSettings().lqr_design).table(), simulation_model())
    memo = jobs.SharedMemo(tmp_path, poll=0.01)
    key = jobs.scenario_key("push", controller, params)
    assert memo.claim(key)  # "another stage" (this process, alive) claims push
    ran = []
    monkeypatch.setattr(jobs, "_scenario_job", lambda item: ran.append(item[0]) or (f"outcome {item[0]}", None, None))
    threading.Timer(0.2, memo.__setitem__, (key, ("outcome of the other stage", None, None))).start()
    progress = _Steps(1)
    progress.memo = memo
    out = jobs.run_scenarios(controller, params, ["push", "cruise_lean"], progress)
    assert ran == ["cruise_lean"]  # push was not run here
    assert [o for o, _, _ in out] == ["outcome of the other stage", "outcome cruise_lean"]
    assert progress.steps == ["cruise_lean", "push (the same run as an earlier stage's)"]
    assert jobs.scenario_key("cruise_lean", controller, params) in memo  # stored for the stages after it

    def fails(item):
        raise RuntimeError("boom")

    monkeypatch.setattr(jobs, "_scenario_job", fails)
    with pytest.raises(RuntimeError):
        jobs.run_scenarios(controller, params, ["heading_step"], progress)
    assert memo.wait(jobs.scenario_key("heading_step", controller, params)) is None  # released: a waiter runs it
