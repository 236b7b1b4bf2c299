"""Backends: the same study gives the same records in-process, in a process pool and on Dask."""

from __future__ import annotations

import logging

import pytest

import spherectl as sc
from spherectl.studies.tasks import allow_plugin

allow_plugin("tests.study_helpers")  # the test task functions: a study may name them only once allowed


def _study(task=None, n=12):
    # a Latin hypercube over the pendulum: some samples break the triangle inequality (invalid),
    # the rest are onset sweeps; identical records need bit-identical floating point everywhere
    return sc.study_from_dict({
        "name": "backends",
        "space": {"method": "latin_hypercube", "samples": n, "seed": 11, "parameters": {
            "pendulum_mass": {"relative": 0.2},
            "pendulum_inertia_zz": {"distribution": "normal", "relative_std": 0.25},
            "spin_damping": {"distribution": "lognormal", "sigma": 0.3}}},
        "task": task or {"kind": "onset_speed", "speeds": [0.0, 0.25, 0.5, 1.0]},
    }, source="backends.toml")


def _strip(records):
    return sorted(({k: v for k, v in r.items() if k != "elapsed_s"} for r in records), key=lambda r: r["index"])


def test_same_records_in_process_process_pool_and_dask(tmp_path):
    study = _study()
    runs = {}
    for backend, workers in (("inprocess", 1), ("processes", 2), ("dask", 2)):
        runs[backend] = sc.run_study(study, tmp_path / backend, backend=backend, workers=workers,
                                     progress=False, plots=False)
    reference = _strip(runs["inprocess"].records)
    statuses = {r["status"] for r in reference}
    assert statuses == {"ok", "invalid"}, statuses  # the study exercises both paths
    assert len(reference) == 12
    assert _strip(runs["processes"].records) == reference
    assert _strip(runs["dask"].records) == reference
    assert runs["processes"].backend == "processes with 2 workers"
    assert runs["dask"].backend.startswith("dask at tcp://127.0.0.1:")
    for run in runs.values():
        assert run.summary["counts"] == runs["inprocess"].summary["counts"]


def test_process_pool_isolates_a_sample_that_kills_its_worker(tmp_path):
    study = sc.study_from_dict({
        "space": {"method": "grid", "parameters": {"pendulum_mass": {"values": [12.0, 13.0, 16.0, 14.0, 15.0, 12.5]}}},
        "task": {"kind": "tests.study_helpers:die", "limit": 15.5}}, source="die.toml")
    run = sc.run_study(study, tmp_path, backend="processes", workers=2, progress=False, plots=False)
    status = {r["parameters"]["pendulum_mass"]: r["status"] for r in run.records}
    assert status == {12.0: "ok", 13.0: "ok", 16.0: "failed", 14.0: "ok", 15.0: "ok", 12.5: "ok"}
    dead = [r for r in run.records if r["status"] == "failed"][0]
    assert dead["error"].startswith("worker: BrokenProcessPool")


def test_dask_at_a_scheduler_address(tmp_path):
    from distributed import LocalCluster

    study = _study({"kind": "tests.study_helpers:flaky", "limit": 15.0}, n=8)
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=True, host="127.0.0.1", scheduler_port=0,
                      dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR) as cluster:
        run = sc.run_study(study, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False, plots=False)
    assert run.backend == f"dask at {cluster.scheduler_address} with 2 workers"
    local = sc.run_study(study, tmp_path / "local", backend="inprocess", progress=False, plots=False)
    assert _strip(run.records) == _strip(local.records)
    assert any(r["status"] == "failed" and "over the limit" in r["error"] for r in run.records)


def test_backend_arguments_are_checked():
    with pytest.raises(sc.ParameterError, match=r"backend 'dusk' is not a backend \(did you mean 'dask'\?\)"):
        sc.make_backend("dusk")
    with pytest.raises(sc.ParameterError, match="needs the dask backend"):
        sc.make_backend("processes", scheduler="tcp://127.0.0.1:1")
    with pytest.raises(sc.ParameterError, match="runs one call at a time"):
        sc.make_backend("inprocess", workers=2)
    with pytest.raises(sc.ParameterError, match=r"workers = 0 must be an integer >= 1"):
        sc.make_backend("processes", workers=0)
    assert sc.make_backend("processes").workers >= 1


def test_unreachable_scheduler_is_a_clear_error(tmp_path):
    backend = sc.DaskBackend(1, scheduler="tcp://127.0.0.1:9", timeout=2.0)
    with pytest.raises(sc.ParameterError, match=r"could not start or reach the Dask scheduler at tcp://127.0.0.1:9"):
        backend.start()
