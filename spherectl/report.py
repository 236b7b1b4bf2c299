"""The analysis report: stages, their cache, the summary, ``report.json`` and ``index.html``.

``spherectl report`` (:mod:`spherectl.report_cli`) tells the whole story of one robot design in
stages (:data:`STAGES`, computed in :mod:`spherectl.report_stages`):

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
``mpc``        the MPC of :mod:`spherectl.mpc`, verified by the same scenarios, when that module
               is importable; otherwise the stage fails with the import error as its reason.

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
:mod:`spherectl.report_html`: figures embedded as base64 PNG, the animation as a base64 GIF),
and every image also as a file under ``DIR/figures/``.
"""

from __future__ import annotations

import base64
import dataclasses
import functools
import hashlib
import json
import math
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from .fileio import atomic_write_bytes, to_jsonable
from .exceptions import ParameterError
from .params import RobotParams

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
    "summarise",
]

DEFAULT_LQR_DESIGN = Path(__file__).resolve().parent.parent / "controllers" / "lqr_cruise.toml"
"""The LQR design file the report uses unless told otherwise."""

DEFAULT_MPC_DESIGN = Path(__file__).resolve().parent.parent / "controllers" / "mpc_cruise.toml"
"""The MPC design file of the report's ``mpc`` stage (its contents and its LQR file's are part of
the stage's cache key)."""

_CACHE_FORMAT = 1
_MOBILITY_FIELDS = ("shell_mass", "pendulum_mass", "pendulum_offset", "shell_radius")


# ---------------------------------------------------------------------- data
@dataclass(frozen=True)
class Image:
    """One image of a stage.

    Attributes
    ----------
    name : str
        File-name stem, unique within the stage.
    title : str
        Caption shown in the page.
    data : bytes
        The encoded image.
    mime : str
        ``image/png`` or ``image/gif``.
    """

    name: str
    title: str
    data: bytes = field(repr=False)
    mime: str = "image/png"

    @property
    def suffix(self) -> str:
        """File suffix for :attr:`mime`."""
        return ".gif" if self.mime == "image/gif" else ".png"

    def to_dict(self) -> dict:
        """Plain dict with the data as base64 (the cache format)."""
        return {"name": self.name, "title": self.title, "mime": self.mime,
                "base64": base64.b64encode(self.data).decode("ascii")}

    @classmethod
    def from_dict(cls, d: dict) -> "Image":
        """Inverse of :meth:`to_dict`."""
        return cls(d["name"], d["title"], base64.b64decode(d["base64"]), d["mime"])


@dataclass
class StageOutput:
    """What a stage computes.

    Attributes
    ----------
    data : dict
        JSON-ready numbers and tables (what ``report.json`` holds for the stage).
    images : list of Image
    criteria : list of dict
        Pass/fail criteria, each ``{"name", "criterion", "passed"}`` (``passed`` True, False, or
        None where the thesis gives a figure without a tolerance).
    """

    data: dict
    images: list = field(default_factory=list)
    criteria: list = field(default_factory=list)


@dataclass(frozen=True)
class Stage:
    """One stage of the report.

    Attributes
    ----------
    name : str
    title : str
    params_used : tuple of str or None
        Parameter fields the stage reads (None: all), for its cache key.
    run : callable
        ``run(params, settings, progress) -> StageOutput``; *progress* has ``total(n)`` and
        ``step(text)``.
    """

    name: str
    title: str
    params_used: tuple | None
    run: Callable


@dataclass
class StageRecord:
    """One stage's result in a run.

    Attributes
    ----------
    name, title : str
    status : {"completed", "failed"}
    reason : str
        Why it failed (empty when completed).
    key : str
        Its cache key.
    seconds : float
        Wall time of the computation (of the original run when reused).
    cached : bool
        Reused from the cache in this run.
    output : StageOutput or None
    """

    name: str
    title: str
    status: str
    reason: str
    key: str
    seconds: float
    cached: bool
    output: StageOutput | None = None

    @property
    def passed(self) -> bool:
        """Completed and no criterion failed."""
        return self.status == "completed" and all(c["passed"] is not False for c in self.output.criteria)

    def to_dict(self, *, images: str = "files") -> dict:
        """Plain dict; *images* ``"files"`` lists each image's file, ``"base64"`` embeds it."""
        out = {"name": self.name, "title": self.title, "status": self.status, "passed": self.passed,
               "reason": self.reason, "key": self.key, "seconds": self.seconds, "cached": self.cached}
        if self.output is not None:
            out["data"] = self.output.data
            out["criteria"] = self.output.criteria
            out["images"] = [i.to_dict() if images == "base64" else
                             {"name": i.name, "title": i.title, "mime": i.mime,
                              "file": f"figures/{self.name}_{i.name}{i.suffix}"} for i in self.output.images]
        return out


# ---------------------------------------------------------------------- settings
@dataclass(frozen=True)
class ReportSettings:
    """What the report computes, and on which grids.

    Attributes
    ----------
    sweep_speeds : (float, float, int)
        ``(start, stop, n)`` [m/s] of the eigenvalue sweeps (default 0 to 10 m/s, 401 speeds).
    servo_kp, servo_kd : float
        Tilt servo gains of the ``servo`` sweep [N m/rad], [N m s/rad] (default 20, 1).
    lqr_design : LqrConfig or None
        The LQR design; None reads :data:`DEFAULT_LQR_DESIGN`.
    scenarios : tuple of str
        Verification scenarios run for each controller (default: all of
        :data:`~spherectl.verification.SCENARIOS`).
    stability_speeds : (float, float, int)
        ``(start, stop, n)`` [m/s] of the frozen-speed scan for the speed range a controller
        stabilises (default 0 to 30 m/s, 121 speeds).
    margins : bool
        Compute the LQR loop margins per grid speed (about 10 s).
    checks : {"full", "quick"}
        ``full``: the checks exactly as ``spherectl check`` runs them; ``quick``: the energy and
        errata runs shortened to 2 s and 1 s.
    thesis_scenarios : bool
        Run the five chapter-5.3 scenarios.
    animation_seconds : float
        Length of the closed-loop nutation-case animation [s] (0: none).
    animation_fps : float
        Its frame rate [1/s].
    """

    sweep_speeds: tuple = (0.0, 10.0, 401)
    servo_kp: float = 20.0
    servo_kd: float = 1.0
    lqr_design: object = None
    scenarios: tuple = ("cruise_lean", "speed_steps", "heading_step", "figure_eight", "push", "mismatch")
    stability_speeds: tuple = (0.0, 30.0, 121)
    margins: bool = True
    checks: str = "full"
    thesis_scenarios: bool = True
    animation_seconds: float = 4.0
    animation_fps: float = 8.0

    def __post_init__(self) -> None:
        from .schedule import LqrConfig, load_lqr_config
        from .verification import SCENARIOS

        for name in ("sweep_speeds", "stability_speeds"):
            object.__setattr__(self, name, _grid(name, getattr(self, name)))
        for name in ("servo_kp", "servo_kd", "animation_seconds", "animation_fps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value < 0 or (name == "animation_fps" and value == 0):
                raise ParameterError(f"{name} = {value!r} is not allowed: it must be a finite number >= 0"
                                     + (" (> 0 for animation_fps)" if name == "animation_fps" else ""))
        if self.checks not in ("full", "quick"):
            raise ParameterError(f"checks = {self.checks!r} is not one of 'full', 'quick'")
        unknown = [s for s in self.scenarios if s not in SCENARIOS]
        if unknown:
            raise ParameterError(f"scenarios {unknown!r} are not verification scenarios; they are "
                                 f"{', '.join(SCENARIOS)}")
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        design = self.lqr_design
        if design is None:
            design = load_lqr_config(DEFAULT_LQR_DESIGN)
        elif isinstance(design, (str, Path)):
            design = load_lqr_config(design)
        elif not isinstance(design, LqrConfig):
            raise ParameterError(f"lqr_design = {type(design).__name__}: give an LqrConfig, a TOML path or None")
        object.__setattr__(self, "lqr_design", design)

    @classmethod
    def quick(cls, **changes) -> "ReportSettings":
        """A reduced configuration for tests and a first look (tens of seconds): 61-speed
        sweeps, quick checks, no thesis scenarios, verification ``cruise_lean`` and
        ``heading_step`` only, a 21-speed stability scan, no margins, a 2 s animation at 4 fps."""
        base = dict(sweep_speeds=(0.0, 10.0, 61), checks="quick", thesis_scenarios=False,
                    scenarios=("cruise_lean", "heading_step"), stability_speeds=(0.0, 30.0, 21), margins=False,
                    animation_seconds=2.0, animation_fps=4.0)
        base.update(changes)
        return cls(**base)

    def to_dict(self) -> dict:
        """Plain dict (the LQR design as its TOML tables)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["lqr_design"] = self.lqr_design.to_mapping()
        for k in ("sweep_speeds", "stability_speeds", "scenarios"):
            out[k] = list(out[k])
        return out

    def for_stage(self, stage: str) -> dict:
        """The settings *stage* reads (part of its cache key)."""
        d = self.to_dict()
        used = {"model": (), "mobility": (), "checks": ("checks",), "scenarios": ("thesis_scenarios",),
                "sweep": ("sweep_speeds", "servo_kp", "servo_kd"),
                "lqr": ("lqr_design", "scenarios", "stability_speeds", "margins", "animation_seconds",
                        "animation_fps"),
                "mpc": ("scenarios", "stability_speeds")}[stage]
        out = {k: d[k] for k in used}
        if stage == "mpc":
            out["design_files"] = {p.name: (hashlib.sha256(p.read_bytes()).hexdigest() if p.exists() else "missing")
                                   for p in (DEFAULT_MPC_DESIGN, DEFAULT_LQR_DESIGN)}
        return out


def _grid(name, value) -> tuple:
    try:
        start, stop, n = value
        start, stop = float(start), float(stop)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r} must be (start, stop, n) in m/s") from None
    if isinstance(n, bool) or not isinstance(n, int) or n < 2 or not (math.isfinite(start) and math.isfinite(stop)) \
            or start < 0 or stop <= start:
        raise ParameterError(f"{name} = {value!r} is not allowed: need 0 <= start < stop (finite) and an integer "
                             "n >= 2")
    return (start, stop, n)


# ---------------------------------------------------------------------- keys
@functools.lru_cache(maxsize=1)
def source_fingerprint() -> str:
    """SHA-256 of the package's Python source files (names and contents), computed once per
    process (the code a process runs does not change under it)."""
    h = hashlib.sha256()
    for path in sorted(Path(__file__).resolve().parent.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def stage_key(stage: Stage, params: RobotParams, settings: ReportSettings, *, fingerprint: str | None = None) -> str:
    """The cache key of *stage* for *params* and *settings* (module docstring)."""
    from . import __version__

    p = params.to_dict()
    if stage.params_used is not None:
        p = {k: p[k] for k in stage.params_used}
    payload = {"format": _CACHE_FORMAT, "stage": stage.name, "version": __version__,
               "source": fingerprint or source_fingerprint(), "params": p, "settings": settings.for_stage(stage.name)}
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()


# ---------------------------------------------------------------------- report
@dataclass
class Report:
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
        from . import __version__

        return {"format": "spherectl.report", "format_version": 1, "spherectl_version": __version__,
                "parameters": self.params.to_dict(), "settings": self.settings.to_dict(),
                "summary": summarise(self.records),
                "run": {"wall_seconds": self.wall_seconds, "ran": self.ran, "reused": self.reused},
                "stages": {r.name: r.to_dict() for r in self.records}}


def run_report(params: RobotParams, out: str | Path, settings: ReportSettings | None = None, *, fresh: bool = False,
               progress: bool = True, stages=None) -> Report:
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
        A progress bar per stage (tqdm, on stderr).
    stages : sequence of Stage, optional
        Default :data:`STAGES` (tests substitute one).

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
    from tqdm import tqdm

    from .report_html import render_html

    settings = ReportSettings() if settings is None else settings
    stages = STAGES if stages is None else tuple(stages)
    out = Path(out)
    (out / "cache").mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    fingerprint = source_fingerprint()
    records = []
    for stage in stages:
        key = stage_key(stage, params, settings, fingerprint=fingerprint)
        bar = tqdm(total=1, desc=f"{stage.name:<9s} {stage.title}", unit="step", disable=not progress, leave=True)
        cached = None if fresh else _load_cached(out / "cache" / f"{stage.name}.json", key)
        if cached is not None:
            bar.set_postfix_str("reused")
            bar.update(1)
            bar.close()
            records.append(cached)
            continue
        t0 = time.perf_counter()
        try:
            output = stage.run(params, settings, _Progress(bar))
            record = StageRecord(stage.name, stage.title, "completed", "", key, time.perf_counter() - t0, False,
                                 output)
            bar.set_postfix_str("done" if record.passed else "criteria failed")
        except Exception as exc:  # a failed stage is reported, and the others still run
            reason = f"{type(exc).__name__}: {exc}"
            where = traceback.extract_tb(exc.__traceback__)[-1]
            record = StageRecord(stage.name, stage.title, "failed",
                                 f"{reason} (at {Path(where.filename).name}:{where.lineno})", key,
                                 time.perf_counter() - t0, False, None)
            bar.set_postfix_str("FAILED")
        bar.close()
        _write_json(out / "cache" / f"{stage.name}.json", record.to_dict(images="base64"))
        records.append(record)
    report = Report(params, settings, records, out, time.perf_counter() - start)
    for r in records:
        for image in (r.output.images if r.output else []):
            atomic_write_bytes(out / "figures" / f"{r.name}_{image.name}{image.suffix}", image.data)
    data = report.to_dict()
    _write_json(out / "report.json", data)
    atomic_write_bytes(out / "index.html", render_html(report, data["summary"]).encode("utf-8"))
    return report


class _Progress:
    """The handle a stage reports its progress through."""

    def __init__(self, bar):
        self._bar = bar

    def total(self, n: int) -> None:
        self._bar.reset(total=max(int(n), 1))

    def step(self, text: str = "") -> None:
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




def _write_json(path: Path, data: dict) -> Path:
    return atomic_write_bytes(path, (json.dumps(to_jsonable(data), indent=1, allow_nan=False) + "\n").encode())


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
    from . import report_stages as s

    return (
        Stage("model", "model summary: parameters and derived quantities", None, s.model_stage),
        Stage("mobility", "mobility limits (thesis 2.6)", _MOBILITY_FIELDS, s.mobility_stage),
        Stage("checks", "thesis checks (chapter 5.3) and closed forms", None, s.checks_stage),
        Stage("scenarios", "thesis scenarios (chapter 5.3)", None, s.scenarios_stage),
        Stage("sweep", "eigenvalue sweep per tilt mode, onset speeds", None, s.sweep_stage),
        Stage("lqr", "LQR design and closed-loop verification", None, s.lqr_stage),
        Stage("mpc", "MPC design and closed-loop verification", None, s.mpc_stage),
    )


STAGES: tuple = _stages()
"""The report's stages, in order (module docstring)."""
