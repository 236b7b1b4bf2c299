"""Running a batch study: each sample on a backend, records streamed to disk, resumable.

:func:`run_study` writes into an output folder:

* ``study.json``: the study (robot, space, task, kept figures) and its fingerprint, written
  before the first sample; a folder holding another study's fingerprint is refused;
* ``records.jsonl``: one record per finished sample, appended as each finishes
  (:class:`~spherectl.studies.results.RecordFile`); a sample that raises is recorded with its
  error and the study goes on;
* at the end ``summary.json`` (atomically), ``records.csv`` and the plots.

Run again into the same folder, it resumes: the finished samples are read back (an incomplete
last line from a crash is cut off), checked against the study's own samples, and only the rest
run, so every sample ends up in the file exactly once. A lock on the folder
(``.lock``, released by the operating system when the process dies) keeps two runs from
writing into it at once.

The work of one sample is :func:`evaluate_sample`, a module-level function of one
:class:`SampleJob`, so it travels to process-pool and Dask workers by reference.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from ..exceptions import ParameterError, did_you_mean
from ..fileio import DirLock, atomic_write_json, atomic_write_text
from ..model.params import RobotParams
from ..progress import progress_bar
from .backends import Backend, make_backend
from .plots import plot_study
from .results import RecordFile, records_csv, summarise, write_summary
from .study import Sample, Study, StudyError, sample_params
from .tasks import task_kind

__all__ = ["SampleJob", "StudyRun", "evaluate_sample", "run_study", "jobs_for", "check_criterion"]


@dataclass(frozen=True)
class SampleJob:
    """Everything a worker needs to evaluate one sample.

    Attributes
    ----------
    index : int
    values : tuple of (str, float)
        The sample's axis values, in the order they are applied.
    base : dict
        The base robot (:meth:`RobotParams.to_dict`).
    function : callable
        The task kind's function.
    settings : dict
    keep : tuple of str
        Figures to keep (empty: all).
    needs_nominal : bool
        Pass the base robot to the function as ``nominal=`` too.
    """

    index: int
    values: tuple
    base: dict
    function: Callable
    settings: dict
    keep: tuple = ()
    needs_nominal: bool = False


@dataclass
class StudyRun:
    """What :func:`run_study` did.

    Attributes
    ----------
    study : Study
    out_dir : Path
    records : list of dict
        Every record of the study (resumed and new), sorted by index.
    resumed : int
        Records found from an earlier run.
    ran : int
        Samples run now.
    summary : dict
        As written to ``summary.json``.
    files : dict
        Name -> path of what was written.
    seconds : float
        Wall time of this run [s].
    backend : str
        The backend's one-line description.
    """

    study: Study
    out_dir: Path
    records: list
    resumed: int
    ran: int
    summary: dict
    files: dict
    seconds: float
    backend: str

    @property
    def throughput(self) -> float:
        """Samples run now per second of wall time (0 if none ran)."""
        return self.ran / self.seconds if self.ran and self.seconds > 0 else 0.0


def evaluate_sample(job: SampleJob) -> dict:
    """Run one sample and return its record (never raises for a failing sample).

    Parameters
    ----------
    job : SampleJob

    Returns
    -------
    dict
        ``index``, ``parameters``, ``status`` ("ok", "failed", "invalid"), ``figures``,
        ``error`` (``"Type: message"`` or ``None``) and ``elapsed_s`` [s].
    """
    start = time.perf_counter()
    record: dict[str, Any] = {"index": job.index, "parameters": {a: float(v) for a, v in job.values},
                              "status": "ok", "figures": {}, "error": None}
    try:
        nominal = RobotParams.from_dict(job.base)
        params = sample_params(nominal, job.values)
    except ParameterError as exc:
        record.update(status="invalid", error=f"{type(exc).__name__}: {exc}")
    else:
        try:
            extra = {"nominal": nominal} if job.needs_nominal else {}
            record["figures"] = _clean_figures(job.function(params, dict(job.settings), **extra), job.keep)
        except Exception as exc:  # a failing sample is a result, not the end of the study
            record.update(status="failed", figures={}, error=f"{type(exc).__name__}: {exc}")
    record["elapsed_s"] = time.perf_counter() - start
    return record


def jobs_for(study: Study, samples: list[Sample] | None = None) -> list[SampleJob]:
    """One :class:`SampleJob` per sample of *study* (default: all of them)."""
    kind = task_kind(study.task)
    base = study.base.to_dict()
    return [SampleJob(s.index, s.values, base, kind.function, study.settings, study.keep, kind.needs_nominal)
            for s in (study.samples() if samples is None else samples)]


def check_criterion(study: Study, criterion: str | None) -> None:
    """Refuse, before any sample runs, a *criterion* that is not a figure the study's task returns
    (its kept figures, or the kind's declared ones); one the kind does not declare is let through."""
    if criterion is None:
        return
    names = list(study.keep) or task_kind(study.task).figure_names(study.settings)
    if names is not None and criterion not in names:
        raise StudyError(f"--criterion {criterion!r} is not a figure of task {study.task!r}"
                         f"{did_you_mean(criterion, names)}; figures: {', '.join(names)}")


def run_study(study: Study, out_dir: str | Path, *, backend: str | Backend = "processes", workers: int | None = None,
              scheduler: str | None = None, progress: bool = True, plots: bool = True, fsync: bool = True,
              criterion: str | None = None) -> StudyRun:
    """Run (or resume) *study* into *out_dir* (see the module docstring).

    Parameters
    ----------
    study : Study
    out_dir : str or Path
    backend : {"inprocess", "processes", "dask"} or Backend
        Where the samples run (:mod:`spherectl.studies.backends`); default a local process pool.
    workers : int, optional
        Worker count (default: one per core).
    scheduler : str, optional
        Address of a Dask scheduler (implies ``backend="dask"``).
    progress : bool
        Show a progress bar (rate and time remaining).
    plots : bool
        Draw the plots at the end.
    fsync : bool
        Flush each record to the disk (see :class:`~spherectl.studies.results.RecordFile`).
    criterion : str, optional
        A boolean figure that marks the failure region in the plots.

    Returns
    -------
    StudyRun

    Raises
    ------
    StudyError
        The folder holds another study, another run holds it, or its records are damaged.

    Examples
    --------
    >>> import spherectl as sc, tempfile
    >>> study = sc.study_from_dict({"space": {"method": "grid", "parameters": {
    ...     "pendulum_mass": {"values": [12.0, 15.0]}}}, "task": {"kind": "onset_speed",
    ...     "speeds": [0.0, 0.5, 1.0]}})
    >>> run = sc.run_study(study, tempfile.mkdtemp(), backend="inprocess", progress=False, plots=False)
    >>> run.summary["counts"]
    {'ok': 2, 'failed': 0, 'invalid': 0}
    """
    if scheduler is not None and backend == "processes":
        backend = "dask"
    check_criterion(study, criterion)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    engine = backend if isinstance(backend, Backend) else make_backend(
        backend, workers=workers, scheduler=scheduler)  # an unreachable scheduler fails here, before any file
    with DirLock(out, error=StudyError, who="another run of a study"):
        _claim(study, out)
        store = RecordFile(out / "records.jsonl", fsync=fsync)
        samples = study.samples()
        previous = store.recover()
        by_index = {s.index: s for s in samples}
        for record in previous:
            sample = by_index.get(record["index"])
            if sample is None or record["parameters"] != {a: float(v) for a, v in sample.values}:
                raise StudyError(f"{out}: record of sample {record['index']} does not match this study's samples "
                                 "(the records belong to another study); use a new output folder")
        done = {r["index"] for r in previous}
        pending = [s for s in samples if s.index not in done]
        records = list(previous)
        description = engine.describe()
        if pending:
            bar = progress_bar(len(samples), initial=len(done), unit="sample", disable=not progress,
                               desc=study.name, dynamic_ncols=True, smoothing=0.1)
            failures = sum(1 for r in previous if r["status"] != "ok")
            try:
                with engine:
                    description = engine.describe()
                    for job, record, error in engine.map_unordered(evaluate_sample, jobs_for(study, pending)):
                        if error is not None:
                            record = {"index": job.index, "parameters": {a: float(v) for a, v in job.values},
                                      "status": "failed", "figures": {}, "elapsed_s": None,
                                      "error": f"worker: {type(error).__name__}: {error}"}
                        store.append(record)
                        records.append(record)
                        failures += record["status"] != "ok"
                        bar.update(1)
                        if failures:
                            bar.set_postfix(not_ok=failures, refresh=False)
            finally:
                bar.close()
                store.close()
        records.sort(key=lambda r: r["index"])
        summary = summarise(study, records)
        summary["backend"] = description
        files = {"study": out / "study.json", "records": store.path, "summary": write_summary(summary, out)}
        atomic_write_text(out / "records.csv", records_csv(study, records), durable=True)
        files["csv"] = out / "records.csv"
        if plots:
            files.update(plot_study(study, records, out, criterion=criterion))
    return StudyRun(study, out, records, len(previous), len(pending), summary, files,
                    time.perf_counter() - start, description)


# ====================================================================== helpers
def _clean_figures(figures: Any, keep: tuple) -> dict:
    if not isinstance(figures, Mapping):
        raise TypeError(f"the task returned a {type(figures).__name__}, not a dict of figures")
    if keep:
        missing = [k for k in keep if k not in figures]
        if missing:
            raise KeyError(f"the task did not return the kept figure(s) {missing}; it returned {sorted(figures)}")
        figures = {k: figures[k] for k in keep}
    out = {}
    for name, value in figures.items():
        if isinstance(value, (np.bool_, bool)):
            out[name] = bool(value)
        elif isinstance(value, (np.integer, int)):
            out[name] = int(value)
        elif isinstance(value, (np.floating, float)):
            out[name] = float(value) if math.isfinite(value) else None
        elif value is None or isinstance(value, str):
            out[name] = value
        else:
            raise TypeError(f"figure {name!r} is a {type(value).__name__}; figures must be numbers, booleans, "
                            "strings or None")
    return out


def _claim(study: Study, out: Path) -> None:
    path = out / "study.json"
    if path.exists():
        try:
            held = json.loads(path.read_text()).get("fingerprint")
        except ValueError:
            held = None
        if held != study.fingerprint:
            raise StudyError(f"{out} holds another study (fingerprint {str(held)[:12]}, this one "
                             f"{study.fingerprint[:12]}): its robot, space, task or kept figures differ; use a new "
                             "--out folder, or the original study file to resume")
        return
    if (out / "records.jsonl").exists():
        raise StudyError(f"{out} has records.jsonl but no study.json: it is not a folder this program wrote; use a "
                         "new --out folder")
    atomic_write_json(path, study.to_dict(), indent=2, durable=True)
