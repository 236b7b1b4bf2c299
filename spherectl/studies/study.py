"""Batch studies: a parameter space, a task per sample and the figures to keep, from a TOML file.

A **study** says which robot to start from, how to draw samples of some of its parameters (a
full grid, a Latin hypercube or independent random draws, each parameter with its own range or
distribution, reproducible from a seed), which **task** runs on every sample (a kind from the
registry in :mod:`spherectl.studies.tasks`, with its settings) and which of the task's figures to keep.
:func:`load_study` reads and checks a file, naming every wrong key with a "did you mean";
:meth:`Study.samples` draws the samples; :func:`spherectl.studies.run.run_study` runs them.

Schema::

    name = "robustness"              # identifier (default: the file's stem)
    description = "..."              # free text

    [robot]                          # optional: the base robot
    preset = "thesis"                # replaces the caller's base (the command's --preset/--params)
    pendulum_mass = 12.0             # any RobotParams field, over that base

    [space]
    method = "latin_hypercube"       # "grid", "latin_hypercube" or "random"
    samples = 1000                   # latin_hypercube and random only
    seed = 1                         # latin_hypercube and random only (default 0)

    [space.parameters]               # one entry per swept axis, applied in this order
    pendulum_mass = { relative = 0.2 }                      # uniform, nominal * (1 +- 0.2)
    shell_mass = { absolute = 0.1 }                         # uniform, nominal +- 0.1
    pendulum_offset = { low = 0.05, high = 0.2 }            # uniform between bounds
    rolling_damping = { distribution = "normal", relative_std = 0.1 }   # mean: the nominal
    spin_damping = { distribution = "lognormal", sigma = 0.3 }          # median: the nominal
    # grid: values = [...] or points = N with a range (low/high, relative or absolute)

    [task]
    kind = "onset_speed"             # a task kind (spherectl.studies.tasks.TASKS, an entry point, or MODULE:function with --allow-plugin MODULE)
    tilt_mode = "locked"             # the kind's settings
    speeds = { start = 0.0, stop = 2.0, num = 9 }

    [figures]
    keep = ["onset_speed"]           # default: every figure of the task
    rank_by = "onset_speed"          # the worst samples by this figure (default: the task's)
    worst = "lowest"                 # "lowest" or "highest"
    worst_count = 10

Axis names are those of :data:`spherectl.PARAMETER_AXES`: every robot parameter (a vector field
by component, ``pendulum_inertia_yy``) and the derived axes such as
``shell_inertia_transverse`` (Ixx = Izz together, so the shell stays axisymmetric). The nominal
value of an axis, for relative ranges and default means, is its value at the base robot. A
sample whose parameters are not a valid robot (say the inertias break the triangle inequality)
is recorded with status ``"invalid"``, not dropped.

Normal and log-normal axes are drawn through their inverse distribution function from the same
uniform numbers as uniform axes, so a Latin hypercube stratifies them too.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..bounds import check_bound
from ..exceptions import ParameterError, StudyError, did_you_mean
from ..fileio import read_toml, to_jsonable
from ..model.params import RobotParams, robot_from_sources
from ..schema import check_table, integer, number, number_list, string, string_list, table
from ..stability.axes import PARAMETER_AXES, apply_parameter
from .tasks import TASKS, task_kind

__all__ = [
    "StudyError",
    "Factor",
    "Sample",
    "Study",
    "SAMPLING_METHODS",
    "DISTRIBUTIONS",
    "load_study",
    "study_from_dict",
    "axis_value",
    "sample_params",
]

SAMPLING_METHODS: tuple[str, ...] = ("grid", "latin_hypercube", "random")
DISTRIBUTIONS: tuple[str, ...] = ("uniform", "normal", "lognormal")

MAX_SAMPLES = 10_000_000
_WORST = ("lowest", "highest")

# The study file's declarative schema (spherectl.schema): each table's keys, types and ranges,
# checked at load; the rules between keys (which range goes with which distribution, what a
# grid takes) are checked by the loader below.
STUDY_SCHEMA = {"name": string(), "description": string(), "robot": table(), "space": table(required=True),
                "task": table(required=True), "figures": table()}
SPACE_SCHEMA = {"method": string(SAMPLING_METHODS, required=True), "samples": integer(1, MAX_SAMPLES),
                "seed": integer(0, 2**63 - 1), "parameters": table(required=True)}
FIGURES_SCHEMA = {"keep": string_list(), "rank_by": string(), "worst": string(_WORST),
                  "worst_count": integer(0, 1_000_000)}
FACTOR_SCHEMA = {"distribution": string(DISTRIBUTIONS), "low": number(), "high": number(),
                 "relative": number("", 0.0), "absolute": number("", 0.0), "mean": number(),
                 "std": number("", 0.0, low_open=True), "relative_std": number("", 0.0, low_open=True),
                 "median": number("", 0.0, low_open=True), "sigma": number("", 0.0, low_open=True),
                 "values": number_list(min_len=1), "points": integer(1)}


# ====================================================================== data
@dataclass(frozen=True)
class Factor:
    """One swept axis: how its values are drawn.

    Attributes
    ----------
    axis : str
        A name of :data:`spherectl.PARAMETER_AXES`.
    distribution : {"uniform", "normal", "lognormal", "values"}
        ``"values"``: an explicit list (grids only).
    nominal : float
        The axis's value at the base robot.
    low, high : float or None
        Bounds of a uniform axis (or the range of a grid axis with ``points``).
    mean, std : float or None
        Of a normal axis.
    median, sigma : float or None
        Of a log-normal axis: ``log(x)`` is normal with mean ``log(median)``, deviation ``sigma``.
    values : tuple of float
        A grid axis's values (given, or ``points`` evenly spaced from ``low`` to ``high``).
    """

    axis: str
    distribution: str
    nominal: float
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None
    median: float | None = None
    sigma: float | None = None
    values: tuple[float, ...] = ()

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Values at the quantiles *u* in (0, 1) (the inverse distribution function)."""
        from scipy.stats import norm  # heavy (0.4 s): only for a normal factor

        u = np.asarray(u, dtype=float)
        if self.distribution == "uniform":
            return self.low + (self.high - self.low) * u
        if self.distribution == "normal":
            return self.mean + self.std * norm.ppf(u)
        if self.distribution == "lognormal":
            return self.median * np.exp(self.sigma * norm.ppf(u))
        raise StudyError(f"axis {self.axis}: a list of values has no distribution function; "
                         "use it with method = \"grid\"")

    def to_dict(self) -> dict:
        """Plain dict (only the fields that apply)."""
        out = {"axis": self.axis, "distribution": self.distribution, "nominal": self.nominal}
        for key in ("low", "high", "mean", "std", "median", "sigma"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        if self.values:
            out["values"] = list(self.values)
        return out


@dataclass(frozen=True)
class Sample:
    """One point of the parameter space: its index in the study and the axis values."""

    index: int
    values: tuple[tuple[str, float], ...]

    @property
    def parameters(self) -> dict[str, float]:
        """``axis -> value``, in the order the axes are applied."""
        return dict(self.values)


@dataclass(frozen=True)
class Study:
    """A validated study (see the module docstring for the schema).

    Attributes
    ----------
    name, description : str
    base : RobotParams
        The robot every sample starts from.
    method : {"grid", "latin_hypercube", "random"}
    factors : tuple of Factor
        The swept axes, applied in this order.
    n_samples : int
        Number of samples (the grid's size for a grid).
    seed : int
    task : str
        The task kind (a registry name, an entry-point name, or ``"module:function"`` of an allowed plugin).
    settings : dict
        The task's settings, checked and completed with its defaults.
    keep : tuple of str
        Figures kept in each record (empty: all the task returns).
    rank_by : str or None
        Figure by which the summary lists the worst samples.
    worst : {"lowest", "highest"}
    worst_count : int
    source : str
        Where the study was read from.
    """

    name: str
    description: str
    base: RobotParams
    method: str
    factors: tuple[Factor, ...]
    n_samples: int
    seed: int
    task: str
    settings: dict
    keep: tuple[str, ...]
    rank_by: str | None
    worst: str
    worst_count: int
    source: str = ""
    figure_units: dict = field(default_factory=dict)

    @property
    def axes(self) -> list[str]:
        """Names of the swept axes."""
        return [f.axis for f in self.factors]

    def samples(self) -> list[Sample]:
        """Every sample of the study, index 0 to ``n_samples - 1`` (deterministic)."""
        if self.method == "grid":
            grids = [f.values for f in self.factors]
            rows = [tuple(float(v) for v in combo) for combo in itertools.product(*grids)]
        else:
            d = len(self.factors)
            if self.method == "latin_hypercube":
                from scipy.stats import qmc  # heavy (0.4 s): only for Latin hypercube sampling

                u = qmc.LatinHypercube(d=d, rng=np.random.default_rng(self.seed)).random(self.n_samples)
            else:
                u = np.random.default_rng(self.seed).random((self.n_samples, d))
            u = np.clip(u, 1e-15, 1.0 - 1e-15)
            cols = [f.ppf(u[:, j]) for j, f in enumerate(self.factors)]
            rows = [tuple(float(c[i]) for c in cols) for i in range(self.n_samples)]
        return [Sample(i, tuple(zip(self.axes, row))) for i, row in enumerate(rows)]

    def to_dict(self) -> dict:
        """What ``study.json`` holds: everything that fixes the records, and the fingerprint."""
        out = self._identity()
        out.update({"name": self.name, "description": self.description, "source": self.source,
                    "rank_by": self.rank_by, "worst": self.worst, "worst_count": self.worst_count,
                    "fingerprint": self.fingerprint})
        return out

    @property
    def fingerprint(self) -> str:
        """SHA-256 of what fixes the records (robot, space, task, kept figures): a resumed study
        must have the same one."""
        text = json.dumps(self._identity(), sort_keys=True, allow_nan=False)
        return hashlib.sha256(text.encode()).hexdigest()

    def _identity(self) -> dict:
        return {"base": self.base.to_dict(), "method": self.method, "n_samples": self.n_samples,
                "seed": self.seed, "factors": [f.to_dict() for f in self.factors], "task": self.task,
                "settings": to_jsonable(self.settings), "keep": list(self.keep)}


# ====================================================================== loading
def load_study(path: str | Path, *, base: RobotParams | None = None, assignments=()) -> Study:
    """Read and check a study file.

    Parameters
    ----------
    path : str or Path
        The TOML file.
    base : RobotParams, optional
        The robot to start from when the file's ``[robot]`` table names no preset (default: the
        thesis preset).
    assignments : sequence of str
        ``"field=value"`` changes applied last (the command line's ``--set``).

    Returns
    -------
    Study

    Raises
    ------
    StudyError
        Missing or unreadable file, unknown key (with a suggestion), wrong type or range.

    Examples
    --------
    >>> import spherectl as sc, tempfile, pathlib
    >>> text = '[space]\\nmethod = "grid"\\n[space.parameters]\\npendulum_mass = { values = [12.0, 15.0] }\\n'
    >>> text += '[task]\\nkind = "onset_speed"\\nspeeds = [0.0, 0.5, 1.0]\\n'
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "s.toml"; _ = path.write_text(text)
    >>> [s.parameters for s in sc.load_study(path).samples()]
    [{'pendulum_mass': 12.0}, {'pendulum_mass': 15.0}]
    """
    path = Path(path)
    data = read_toml(path, "study file", StudyError)
    return study_from_dict(data, source=str(path), base=base, assignments=assignments,
                           root=path.resolve().parent)


def study_from_dict(data: Mapping[str, Any], *, source: str = "<dict>", base: RobotParams | None = None,
                    assignments=(), root: Path | None = None) -> Study:
    """Check a parsed study table (the module docstring gives the schema); see :func:`load_study`.

    *root* is the folder relative paths in the task's settings are taken from (default: the
    working folder).
    """
    where = source
    top = _checked(data, STUDY_SCHEMA, where, "", noun="key")
    name = top.get("name", Path(source).stem)
    description = top.get("description", "")
    robot = _robot(top.get("robot", {}), base, assignments, where)

    space = _checked(top["space"], SPACE_SCHEMA, where, "space", noun="key")
    method = space["method"]
    params_table = space["parameters"]
    if not params_table:
        raise StudyError(f"{where}: [space.parameters] is empty: give at least one axis, e.g. "
                         "pendulum_mass = { relative = 0.2 }")
    factors = tuple(_factor(axis, spec, robot, method, where) for axis, spec in params_table.items())
    if method == "grid":
        for key in ("samples", "seed"):
            if key in space:
                raise StudyError(f"{where}: [space] {key} does not apply to method = \"grid\" (its size is the "
                                 "product of the axes' values); remove it")
        n_samples = math.prod(len(f.values) for f in factors)
        seed = 0
    else:
        if "samples" not in space:
            raise StudyError(f"{where}: [space] samples is missing: method = \"{method}\" draws samples = N "
                             f"(an integer in [1, {MAX_SAMPLES}])")
        n_samples = space["samples"]
        seed = space.get("seed", 0)
    if n_samples > MAX_SAMPLES:
        raise StudyError(f"{where}: the study has {n_samples} samples; at most {MAX_SAMPLES} are allowed")

    task_table = dict(data["task"])
    if "kind" not in task_table:
        raise StudyError(f"{where}: [task] kind is missing; kinds: {', '.join(_task_names())}")
    kind_name = task_table.pop("kind")
    if not isinstance(kind_name, str):
        raise StudyError(f"{where}: [task] kind = {kind_name!r} must be a string")
    kind = task_kind(kind_name, where=where)
    settings = kind.check_settings(task_table, where=where, root=root or Path.cwd())

    figures = _checked(top.get("figures", {}), FIGURES_SCHEMA, where, "figures", noun="key")
    keep = list(figures.get("keep", ()))
    known = kind.figure_names(settings)
    if known is not None:
        for k in keep:
            if k not in known:
                raise StudyError(f"{where}: [figures] keep: {k!r} is not a figure of task {kind.name!r}"
                                 f"{did_you_mean(k, known)}; its figures: {', '.join(known)}")
    if len(set(keep)) != len(keep):
        raise StudyError(f"{where}: [figures] keep = {keep!r} names a figure twice")
    rank_by = figures.get("rank_by", kind.rank_by)
    if rank_by is not None:
        pool = keep or known
        if pool is not None and rank_by not in pool:
            raise StudyError(f"{where}: [figures] rank_by = {rank_by!r} is not a kept figure"
                             f"{did_you_mean(rank_by, pool)}; kept: {', '.join(pool)}")
    worst = figures.get("worst", kind.worst if rank_by == kind.rank_by else "lowest")
    worst_count = figures.get("worst_count", 10)
    return Study(name=name, description=description, base=robot, method=method, factors=factors,
                 n_samples=n_samples, seed=seed, task=kind_name, settings=settings, keep=tuple(keep),
                 rank_by=rank_by, worst=worst, worst_count=worst_count, source=source,
                 figure_units=dict(kind.figures or {}))


# ====================================================================== sample -> robot
def axis_value(params: RobotParams, axis: str) -> float:
    """The value of *axis* (a name of :data:`spherectl.PARAMETER_AXES`) at *params*.

    Examples
    --------
    >>> import spherectl as sc
    >>> sc.axis_value(sc.preset(), "mass_ratio"), sc.axis_value(sc.preset(), "pendulum_inertia_zz")
    (15.0, 3.0)
    """
    if axis not in PARAMETER_AXES:
        raise StudyError(f"unknown parameter axis {axis!r}{did_you_mean(str(axis), PARAMETER_AXES)}; "
                         f"axes: {', '.join(PARAMETER_AXES)}")
    if axis == "mass_ratio":
        return params.pendulum_mass / params.shell_mass
    if axis == "shell_inertia_ratio":
        return params.shell_inertia[1] / params.shell_inertia[0]
    if axis == "shell_inertia_transverse":
        return params.shell_inertia[0]
    if axis == "pendulum_inertia_transverse":
        return params.pendulum_inertia[0]
    for vector in ("shell_inertia", "pendulum_inertia"):
        if axis.startswith(vector + "_"):
            return getattr(params, vector)["xyz".index(axis[-1])]
    return float(getattr(params, axis))


def sample_params(base: RobotParams, values) -> RobotParams:
    """*base* with each ``(axis, value)`` of *values* applied in turn (validated).

    Raises
    ------
    ParameterError
        The result is not a valid robot (the sample is then recorded as ``"invalid"``).
    """
    p = base
    for axis, value in (values.items() if isinstance(values, Mapping) else values):
        p = apply_parameter(p, axis, float(value))
    return p


# ====================================================================== helpers
def _robot(table, base, assignments, where) -> RobotParams:
    try:
        return robot_from_sources(base, tables=[table], assignments=assignments)
    except (ParameterError, TypeError) as exc:
        raise StudyError(f"{where}: [robot] {exc}") from None


def _factor(axis, spec, robot, method, where) -> Factor:
    at = f"[space.parameters] {axis}"
    if axis not in PARAMETER_AXES:
        raise StudyError(f"{where}: [space.parameters] {axis!r} is not a parameter axis"
                         f"{did_you_mean(str(axis), PARAMETER_AXES)}; axes: {', '.join(PARAMETER_AXES)}")
    spec = _checked(spec, FACTOR_SCHEMA, where, f"space.parameters.{axis}", noun="key")
    nominal = axis_value(robot, axis)
    nums = {k: v for k, v in spec.items() if k not in ("distribution", "values", "points")}
    dist = spec.get("distribution", "uniform")
    if method == "grid":
        if "distribution" in spec and dist != "uniform":
            raise StudyError(f"{where}: {at}.distribution = {dist!r} does not apply to a grid; give values = [...] "
                             "or points = N with a range, or use method = \"latin_hypercube\" or \"random\"")
        if "values" in spec:
            _only(spec, ("values",), at, where, "values = [...] stands alone")
            return Factor(axis, "values", nominal, values=spec["values"])
        if "points" not in spec:
            raise StudyError(f"{where}: {at}: a grid axis needs values = [...] or points = N with a range "
                             "(low/high, relative or absolute)")
        points = spec["points"]
        check_bound("points", points, f"{where}: {at}.points")
        low, high = _uniform_range(spec, nums, nominal, at, where, extra=("points",))
        grid = np.linspace(low, high, points) if points > 1 else np.array([0.5 * (low + high)])
        return Factor(axis, "values", nominal, low=low, high=high, values=tuple(float(v) for v in grid))
    for key in ("values", "points"):
        if key in spec:
            raise StudyError(f"{where}: {at}.{key} applies to method = \"grid\" only; for {method} give a range "
                             "or a distribution")
    if dist == "uniform":
        low, high = _uniform_range(spec, nums, nominal, at, where)
        return Factor(axis, "uniform", nominal, low=low, high=high)
    if dist == "normal":
        _only(spec, ("distribution", "mean", "std", "relative_std"), at, where, "a normal axis takes mean and std "
              "(or relative_std)")
        mean = nums.get("mean", nominal)
        std = _spread(nums, "std", "relative_std", mean, at, where)
        return Factor(axis, "normal", nominal, mean=mean, std=std)
    _only(spec, ("distribution", "median", "sigma"), at, where, "a log-normal axis takes median and sigma")
    median = nums.get("median", nominal)
    if not median > 0:
        raise StudyError(f"{where}: {at}: the median defaults to the nominal {median!r}, which must be > 0 (a "
                         "log-normal value is positive); give median = ...")
    if "sigma" not in nums:
        raise StudyError(f"{where}: {at}.sigma is missing: a log-normal axis needs sigma > 0 (the deviation of "
                         "log(value))")
    return Factor(axis, "lognormal", nominal, median=median, sigma=nums["sigma"])


def _uniform_range(spec, nums, nominal, at, where, extra=()):
    ways = [k for k in ("relative", "absolute", "low") if k in spec]
    if "high" in spec and "low" not in spec:
        raise StudyError(f"{where}: {at}: high is given without low")
    if len(ways) != 1:
        raise StudyError(f"{where}: {at}: give exactly one range: relative = 0.2 (nominal * (1 +- 0.2)), "
                         f"absolute = 0.1 (nominal +- 0.1) or low and high; got {ways or 'none'}")
    if ways == ["relative"]:
        _only(spec, ("distribution", "relative") + extra, at, where, "relative stands alone")
        rel = nums["relative"]
        if not 0 <= rel:
            raise StudyError(f"{where}: {at}.relative = {rel!r} must be >= 0 (a fraction: 0.2 for +-20 %)")
        low, high = nominal * (1 - rel), nominal * (1 + rel)
        low, high = min(low, high), max(low, high)
    elif ways == ["absolute"]:
        _only(spec, ("distribution", "absolute") + extra, at, where, "absolute stands alone")
        delta = nums["absolute"]
        if not 0 <= delta:
            raise StudyError(f"{where}: {at}.absolute = {delta!r} must be >= 0 (the half-width of the range)")
        low, high = nominal - delta, nominal + delta
    else:
        _only(spec, ("distribution", "low", "high") + extra, at, where, "low and high go together")
        if "high" not in spec:
            raise StudyError(f"{where}: {at}: low is given without high")
        low, high = nums["low"], nums["high"]
        if not low <= high:
            raise StudyError(f"{where}: {at}: low = {low!r} must not exceed high = {high!r}")
    return float(low), float(high)


def _spread(nums, key, rel_key, mean, at, where):
    if (key in nums) == (rel_key in nums):
        raise StudyError(f"{where}: {at}: give exactly one of {key} and {rel_key}")
    value = nums[key] if key in nums else nums[rel_key] * abs(mean)
    if not value > 0:
        raise StudyError(f"{where}: {at}.{key if key in nums else rel_key} = "
                         f"{nums.get(key, nums.get(rel_key))!r} must be > 0")
    return float(value)


def _only(spec, allowed, at, where, hint):
    extra = [k for k in spec if k not in allowed]
    if extra:
        raise StudyError(f"{where}: {at}: {', '.join(map(repr, extra))} cannot be combined here ({hint})")


def _checked(data, schema, where, name, *, noun) -> dict:
    """:func:`spherectl.schema.check_table`, its one-line error as a :class:`StudyError`."""
    try:
        return check_table(data, schema, where=where, name=name, noun=noun)
    except StudyError:
        raise
    except ParameterError as exc:
        raise StudyError(str(exc)) from None


def _task_names():
    return list(TASKS)
