"""The analysis report: stages, their cache, the summary, ``report.json`` and ``index.html``.

``spherectl report`` (:mod:`spherectl.cli.report`) tells the whole story of one robot design in
stages (:data:`STAGES`, computed in :mod:`spherectl.report.stages`):

``model``      parameters and derived quantities (total mass, centre-of-mass displacement,
               closed-form periods, the largest speed of straight rolling);
``mobility``   the limits of thesis 2.6 (incline, step from rest, usable volume);
``checks``     the thesis checks of chapter 5.3 and the closed forms (``spherectl check``);
``scenarios``  the five thesis scenarios of chapter 5.3 measured against the thesis;
``sweep``      eigenvalues of straight rolling over speed for each tilt mode, the onset speeds
               and the shape of the mode that goes unstable;
``lqr``        the gain-scheduled LQR (``controllers/lqr_cruise.toml``), its frozen-speed closed
               loops, the speed range it stabilises, its loop margins and the closed-loop
               verification on the nonlinear model, with the animation of the nutation case;
``mpc``        the MPC of :mod:`spherectl.control.mpc.base`, verified by the same scenarios, when that module
               is importable; otherwise the stage fails with the import error as its reason;
``estimation`` the output-feedback LQR (``controllers/lqr_cruise_imu.toml``): observability table, EKF
               estimation error with its 3-sigma band, the scenarios with the estimator in the loop beside
               the full-state runs (:mod:`spherectl.report.estimation`).

**Cache.** Each finished stage is stored in ``DIR/cache/<stage>.json`` (atomically) under a key:
the SHA-256 of the parameters the stage reads (every field, except ``mobility``, which reads
only the masses, the pendulum offset and the shell radius), the settings it reads
(:meth:`ReportSettings.for_stage`), the package version and a fingerprint of the package's
source files (so an edited checkout does not reuse stale results). A re-run with the same key
reuses the stage; ``fresh=True`` recomputes everything; a stage that failed is always re-run.

**Failures.** A stage that raises is recorded as ``failed`` with the exception as its reason,
shown in the page; the other stages still run.

**Outputs** (each written atomically): ``DIR/report.json`` (:meth:`Report.to_dict`: every
number the page shows, per stage, and the summary), ``DIR/index.html`` (one self-contained page,
:mod:`spherectl.report.html`: figures embedded as base64 PNG, the animation as a base64 GIF, the
3D replays and interactive plots as plotly figures drawn by the plotly.js embedded once), and
every image also as a file under ``DIR/figures/`` (a plotly figure as ``.json``).

**Variants.** A folder whose ``report.json`` belongs to a robot with other parameters is not
written into unless ``force=True`` (:func:`check_same_robot`; ``--force``).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from .._version import __version__
from ..backends import default_workers, make_backend
from ..exceptions import ParameterError
from ..fileio import atomic_write_bytes, atomic_write_json
from ..progress import progress_bar
from ..model.params import RobotParams
from . import stages as s
from .estimation import estimation_stage
from .html import render_html
from .jobs import RemoteBar, SharedMemo, StepRelay
from .records import Image, ReportDisplay, Stage, StageOutput, StageRecord
from .settings import DEFAULT_LQR_DESIGN, DEFAULT_MPC_DESIGN, ReportSettings

__all__ = [
    "DEFAULT_LQR_DESIGN",
    "DEFAULT_MPC_DESIGN",
    "STAGES",
    "Image",
    "StageOutput",
    "Stage",
    "StageRecord",
    "ReportSettings",
    "Report",
    "stage_key",
    "source_fingerprint",
    "run_report",
    "check_same_robot",
    "summarise",
    "auto_workers",
    "idle_cores",
]

_CACHE_FORMAT = 1
_MOBILITY_FIELDS = ("shell_mass", "pendulum_mass", "pendulum_offset", "shell_radius")


# ---------------------------------------------------------------------- keys
@functools.lru_cache(maxsize=1)
def source_fingerprint() -> str:
    """SHA-256 of every Python source file of the package, in every subpackage (relative paths
    and contents), computed once per process (the code a process runs does not change under it)."""
    h = hashlib.sha256()
    package = Path(__file__).resolve().parent.parent
    for path in sorted(package.rglob("*.py")):
        h.update(path.relative_to(package).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def stage_key(stage: Stage, params: RobotParams, settings: ReportSettings, *, fingerprint: str | None = None) -> str:
    """The cache key of *stage* for *params* and *settings* (module docstring)."""
    p = params.to_dict()
    if stage.params_used is not None:
        p = {k: p[k] for k in stage.params_used}
    payload = {"format": _CACHE_FORMAT, "stage": stage.name, "version": __version__,
               "source": fingerprint or source_fingerprint(), "params": p, "settings": settings.for_stage(stage.name)}
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()


# ---------------------------------------------------------------------- report
@dataclass(repr=False)
class Report(ReportDisplay):
    """The result of :func:`run_report`.

    Attributes
    ----------
    params : RobotParams
    settings : ReportSettings
    records : list of StageRecord
        In the order of :data:`STAGES`.
    out : Path
        The output folder.
    wall_seconds : float
        Wall time of this run.
    """

    params: RobotParams
    settings: ReportSettings
    records: list
    out: Path
    wall_seconds: float = 0.0

    @property
    def ran(self) -> list[str]:
        """Stages computed in this run (not reused)."""
        return [r.name for r in self.records if not r.cached]

    @property
    def reused(self) -> list[str]:
        """Stages reused from the cache."""
        return [r.name for r in self.records if r.cached]

    @property
    def passed(self) -> bool:
        """Every stage completed and no criterion failed."""
        return all(r.passed for r in self.records)

    def record(self, name: str) -> StageRecord:
        """The record of stage *name*."""
        for r in self.records:
            if r.name == name:
                return r
        raise KeyError(f"{name!r} is not a stage of this report: {[r.name for r in self.records]}")

    def to_dict(self) -> dict:
        """The content of ``report.json``."""
        return {"format": "spherectl.report", "format_version": 1, "spherectl_version": __version__,
                "parameters": self.params.to_dict(), "settings": self.settings.to_dict(),
                "summary": summarise(self.records),
                "run": {"wall_seconds": self.wall_seconds, "ran": self.ran, "reused": self.reused},
                "stages": {r.name: r.to_dict() for r in self.records}}


def run_report(params: RobotParams, out: str | Path, settings: ReportSettings | None = None, *, fresh: bool = False,
               progress: bool = True, stages=None, workers: int | None = None, force: bool = False,
               scenario_workers: int | None = None) -> Report:
    """Run the report's stages for *params* and write ``report.json`` and ``index.html`` into *out*.

    Parameters
    ----------
    params : RobotParams
    out : str or Path
        Output folder (created); its ``cache/`` holds the finished stages.
    settings : ReportSettings, optional
        Default :class:`ReportSettings` (the full report).
    fresh : bool
        Recompute every stage, ignoring the cache.
    progress : bool
        Progress per stage on stderr: a tqdm bar on a terminal, one line per step otherwise
        (:func:`spherectl.progress.progress_bar`).
    stages : sequence of Stage, optional
        Default :data:`STAGES` (tests substitute one).
    workers : int, optional
        Uncached stages computed at once, each in its own worker process
        (:class:`~spherectl.backends.ProcessPoolBackend`, longest first; each stage's bar still counts
        its steps: the workers send them, :class:`~spherectl.report.jobs.StepRelay`). Default
        ``None``: one per idle core, at most one per core this process may use and one per stage to
        compute (:func:`auto_workers`) -- so on one core, on a machine other sessions keep busy, or
        with one stage to compute (a rerun after one change), the stages run here, in turn, each
        with its steps on its progress line, as ``workers=1`` always does. The results are the same
        either way; the times side by side: ``benchmarks/bench_report.py`` (figures in README.md).
    force : bool
        Write into *out* even when it holds the report of another robot (other parameters);
        without it that is refused (:func:`check_same_robot`), so a variant never overwrites a
        report silently.

    Returns
    -------
    Report

    Examples
    --------
    >>> import spherectl as sc
    >>> from spherectl.report import ReportSettings, run_report
    >>> report = run_report(sc.preset(), "out/report", ReportSettings.quick(), progress=False)  # doctest: +SKIP
    >>> report.passed  # doctest: +SKIP
    True
    """
    settings = ReportSettings() if settings is None else settings
    stages = STAGES if stages is None else tuple(stages)
    out = Path(out)
    if not force:
        check_same_robot(out, params)
    (out / "cache").mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    fingerprint = source_fingerprint()
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ParameterError(f"workers = {workers!r} is not allowed: an integer >= 1 (1: in turn, here; default: "
                             "one per idle core, at most one per stage to compute)")
    scenario_workers = 1 if scenario_workers is None else scenario_workers
    if isinstance(scenario_workers, bool) or not isinstance(scenario_workers, int) or scenario_workers < 1:
        raise ParameterError(f"scenario_workers = {scenario_workers!r} is not allowed: an integer >= 1 (1, the "
                             "default: the verification scenarios in turn)")
    records: list = [None] * len(stages)
    memo: dict = {}  # scenario outcomes shared by the stages computed here (spherectl.report.jobs.run_scenarios)
    jobs = []
    for i, stage in enumerate(stages):
        key = stage_key(stage, params, settings, fingerprint=fingerprint)
        records[i] = None if fresh else _load_cached(out / "cache" / f"{stage.name}.json", key)
        if records[i] is None:
            jobs.append(_StageJob(i, stage, params, settings, key))
    pool = auto_workers(len(jobs)) if workers is None else min(workers, len(jobs))
    bars, pending = {}, {job.index: job for job in jobs}
    for i, stage in enumerate(stages):
        # a bar per stage that counts the stage's steps (on the pool, the workers send them: StepRelay)
        bar = progress_bar(1, desc=f"{stage.name:<9s} {stage.title}", unit="step", disable=not progress, leave=True)
        if i not in pending:
            bar.set_postfix_str("reused")
            bar.update(1)
            bar.close()
        elif pool <= 1:  # computed here, now, its steps on its bar
            record = _run_stage_job(pending[i], _Progress(bar, scenario_workers, memo))
            bar.set_postfix_str("FAILED" if record.status == "failed" else
                                "done" if record.passed else "criteria failed")
            bar.close()
            _write_json(out / "cache" / f"{stage.name}.json", record.to_dict(images="base64"))
            records[i] = record
        else:
            bar.set_postfix_str("queued")
            bars[i] = bar
    if pool > 1:  # the uncached stages at once on a process pool
        # the longest stages first, so that no core idles at the end (longest-processing-time order)
        jobs.sort(key=lambda j: -_EXPECTED_SECONDS.get(j.stage.name, max(_EXPECTED_SECONDS.values())))
        backend = make_backend("processes", workers=pool, window=len(jobs))
        # the stages on the pool share the run's memo through a folder (spherectl.report.jobs.SharedMemo)
        with StepRelay(bars if progress else None) as relay, backend, \
                tempfile.TemporaryDirectory(prefix="spherectl-memo-") as shared:
            jobs = [dataclasses.replace(job, steps=relay.address, memo=shared) for job in jobs]
            for job, record, error in backend.map_unordered(_run_stage_job, jobs):
                if error is not None:  # the machinery failed (a worker died): the stage failed, the others go on
                    record = StageRecord(job.stage.name, job.stage.title, "failed",
                                         f"{type(error).__name__}: {error}", job.key, 0.0, False, None)
                relay.done(job.index, "FAILED" if record.status == "failed" else
                           f"computed in {record.seconds:.1f} s" if record.passed else "criteria failed")
                _write_json(out / "cache" / f"{job.stage.name}.json", record.to_dict(images="base64"))
                records[job.index] = record
    report = Report(params, settings, records, out, time.perf_counter() - start)
    for r in records:
        for image in (r.output.images if r.output else []):
            atomic_write_bytes(out / "figures" / f"{r.name}_{image.name}{image.suffix}", image.data)
    data = report.to_dict()
    # the page first, report.json last: a run killed while the page (plotly.js, the replays) is written
    # leaves no report.json, so the folder never claims a finished report it does not hold
    atomic_write_bytes(out / "index.html", render_html(report, data["summary"]).encode("utf-8"))
    _write_json(out / "report.json", data)
    return report


def idle_cores(sample: float = 0.25) -> float | None:
    """Cores idle right now: the idle share (idle and I/O wait) of the machine's CPU time in
    ``/proc/stat`` over *sample* seconds, times the core count; None where there is no ``/proc/stat``."""
    def read():
        with open("/proc/stat", encoding="ascii") as f:
            v = [int(x) for x in f.readline().split()[1:9]]  # user nice system idle iowait irq softirq steal
        return v[3] + v[4], sum(v)

    try:
        idle0, total0 = read()
        time.sleep(sample)
        idle1, total1 = read()
    except (OSError, ValueError, IndexError):
        return None
    if total1 <= total0:
        return None
    return (idle1 - idle0) / (total1 - total0) * (os.cpu_count() or 1)


def auto_workers(stages: int) -> int:
    """The default number of stage workers for *stages* stages to compute: one per idle core, at most
    one per core this process may use (:func:`~spherectl.backends.default_workers`) and one per stage;
    1 (in turn, here) with one core, one stage, or less than 1.5 cores idle (:func:`idle_cores`).

    Why idle cores and not cores: Linux shares the CPU fairly between sessions (autogroup scheduling),
    so on a machine that other sessions keep busy a second worker adds no CPU time to this report,
    only its own start-up and models. Measured on the 2-core machine at load average 4 to 5
    (``benchmarks/bench_report.py --modes serial,default``): two workers 333.2 s against 261.2 s in
    turn (0.78x); quiet, two workers finish in about half the time (README)."""
    cores = default_workers()
    if cores < 2 or stages < 2:
        return 1
    idle = idle_cores()
    if idle is None:
        return min(cores, stages)
    return max(1, min(cores, stages, int(idle + 0.5)))


@dataclass(frozen=True)
class _StageJob:
    """One stage to compute, as handed to a worker."""

    index: int
    stage: Stage
    params: RobotParams
    settings: ReportSettings
    key: str
    steps: tuple | None = None  # on the pool with progress shown: (address, authkey) of the parent's StepRelay
    memo: str | None = None  # on the pool: the folder of the run's SharedMemo


_EXPECTED_SECONDS = {"estimation": 25.2, "mpc": 22.0, "lqr": 5.8, "checks": 4.8, "sweep": 2.2, "scenarios": 1.4,
                     "mobility": 0.35, "model": 0.001}
"""Stage times of the full report [s] (thesis parameters, the default pool of two workers on the quiet 2-core
machine, issue 19's final main; the estimation stage's include the LQR stage's full-state runs, which it makes
first and the LQR stage takes from the run's memo): the order the pool takes the stages in (longest first).
Every stage of :data:`STAGES` must be here (a stage not here, as a test's, counts as the longest). The
``estimation`` stage, the longest, was once missing and so taken last: ``--workers 2`` then waited for it alone
at the end (133.6 s on the quiet machine)."""


def _run_stage_job(job: _StageJob, progress: _Progress | None = None) -> StageRecord:
    """Compute one stage (in a worker or here): its record, ``failed`` with the exception's text and
    place if it raised. *progress* receives the stage's steps (none in a worker)."""
    stage, t0 = job.stage, time.perf_counter()
    remote = None if progress is not None or job.steps is None else RemoteBar(job.steps, job.index)
    try:
        if progress is None:
            progress = _Progress(remote, memo=None if job.memo is None else SharedMemo(job.memo))
        output = stage.run(job.params, job.settings, progress)
        return StageRecord(stage.name, stage.title, "completed", "", job.key, time.perf_counter() - t0, False, output)
    except Exception as exc:  # a failed stage is reported, and the others still run
        reason = f"{type(exc).__name__}: {exc}"
        where = traceback.extract_tb(exc.__traceback__)[-1]
        return StageRecord(stage.name, stage.title, "failed", f"{reason} (at {Path(where.filename).name}:{where.lineno})",
                           job.key, time.perf_counter() - t0, False, None)
    finally:
        if remote is not None:
            remote.close()


class _Progress:
    """The handle a stage reports its progress through (in a worker process: through a
    :class:`RemoteBar` when the parent shows progress, else nowhere)."""

    def __init__(self, bar, scenario_workers: int = 1, memo: dict | SharedMemo | None = None):
        self._bar = bar
        self.scenario_workers = scenario_workers  # read by spherectl.report.stages.run_jobs
        # the run's verification outcomes by spherectl.report.stages.scenario_key: the stages computed here
        # share one (the estimation stage's full-state runs are the LQR stage's), the stages on the pool a SharedMemo
        self.memo = {} if memo is None else memo

    def total(self, n: int) -> None:
        if self._bar is not None:
            self._bar.reset(total=max(int(n), 1))

    def step(self, text: str = "") -> None:
        if self._bar is None:
            return
        if text:
            self._bar.set_postfix_str(text)
        self._bar.update(1)


def _load_cached(path: Path, key: str) -> StageRecord | None:
    try:
        d = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if d.get("key") != key or d.get("status") != "completed":
        return None
    output = StageOutput(d["data"], [Image.from_dict(i) for i in d["images"]], d["criteria"])
    return StageRecord(d["name"], d["title"], "completed", "", key, d["seconds"], True, output)




def check_same_robot(out: str | Path, params: RobotParams) -> None:
    """Raise :class:`~spherectl.exceptions.ParameterError` when *out* holds the ``report.json`` of a
    robot with other parameters than *params* (naming the first fields that differ)."""
    path = Path(out) / "report.json"
    try:
        held = json.loads(path.read_text()).get("parameters")
    except (OSError, json.JSONDecodeError, AttributeError):
        return
    if not isinstance(held, dict):
        return
    mine = json.loads(json.dumps(params.to_dict()))
    differ = [k for k in sorted(set(held) | set(mine)) if held.get(k) != mine.get(k)]
    if differ:
        shown = ", ".join(f"{k} {held.get(k)!r} there, {mine.get(k)!r} here" for k in differ[:3])
        raise ParameterError(f"out = {str(out)!r} holds the report of another robot ({shown}"
                             f"{', ...' if len(differ) > 3 else ''}): choose a new folder, or pass --force "
                             "(force=True) to overwrite it")


def _write_json(path: Path, data: dict) -> Path:
    return atomic_write_json(path, data, indent=1)


# ---------------------------------------------------------------------- summary
def summarise(records) -> dict:
    """The summary table on top of the page, from the stage records.

    Returns a dict with ``stages`` (status per stage), ``onsets`` (per tilt mode the first
    speed at which straight rolling loses stability, its mode and frequency), ``controllers``
    (per controller: the speed range it stabilises, tracking and limit figures, or why it is
    unavailable), ``mobility`` (incline and step limits), ``criteria`` (every pass/fail
    criterion of every stage) and ``all_passed``.
    """
    by = {r.name: r for r in records}
    summary = {"stages": [{"name": r.name, "title": r.title, "status": r.status, "passed": r.passed,
                           "reason": r.reason, "cached": r.cached, "seconds": r.seconds} for r in records]}
    sweep = by.get("sweep")
    if sweep is not None and sweep.status == "completed":
        summary["onsets"] = {mode: entry["first_loss"] for mode, entry in sweep.output.data["tilt_modes"].items()}
    controllers = {}
    for name in ("lqr", "mpc"):
        r = by.get(name)
        if r is None:
            continue
        if r.status == "completed":
            controllers[name] = r.output.data["controller"]
        else:
            controllers[name] = {"label": name.upper(), "unavailable": r.reason}
    summary["controllers"] = controllers
    mob = by.get("mobility")
    if mob is not None and mob.status == "completed":
        lim = mob.output.data["limits"]
        summary["mobility"] = {k: lim[k] for k in ("max_incline_deg", "max_step", "max_step_ratio",
                                                   "usable_volume_fraction")}
    summary["criteria"] = [{"stage": r.name, **c} for r in records if r.output for c in r.output.criteria]
    summary["all_passed"] = all(r.passed for r in records)
    return summary


def _stages() -> tuple:
    return (
        Stage("model", "model summary: parameters and derived quantities", None, s.model_stage),
        Stage("mobility", "mobility limits (thesis 2.6)", _MOBILITY_FIELDS, s.mobility_stage),
        Stage("checks", "thesis checks (chapter 5.3) and closed forms", None, s.checks_stage),
        Stage("scenarios", "thesis scenarios (chapter 5.3)", None, s.scenarios_stage),
        Stage("sweep", "eigenvalue sweep per tilt mode, onset speeds", None, s.sweep_stage),
        Stage("lqr", "LQR design and closed-loop verification", None, s.lqr_stage),
        Stage("mpc", "MPC design and closed-loop verification", None, s.mpc_stage),
        Stage("estimation", "output feedback: observability, estimation error, full state vs estimator in the loop",
              None, estimation_stage),
    )


STAGES: tuple = _stages()
"""The report's stages, in order (module docstring)."""
