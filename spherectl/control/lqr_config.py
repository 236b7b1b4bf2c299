"""A scheduled-LQR design file: its ``[design]`` and ``[weights]`` tables as a validated :class:`LqrConfig`.

A design file (``controllers/lqr_cruise.toml``, read by :func:`load_lqr_config`) names the
controller's sample rate, the speed grid of the gain schedule from standstill to the top speed,
the speed below which the heading is left out of the design, the motor limits, the clip of the
heading error, the anti-windup rule and the LQR weights -- by Bryson's rule in physical units or
raw ``Q`` and ``R``. The schedule is designed from it by :func:`spherectl.control.schedule.design_schedule`.

Optional ``[sensors]`` and ``[estimator]`` tables (:mod:`spherectl.estimation.config`) make it an
output-feedback design: ``spherectl design lqr`` then also verifies the controller on the estimate
(``controllers/lqr_cruise_imu.toml``). A file without them is a full-state design, as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

import tomli_w

from ..exceptions import ParameterError, did_you_mean
from ..fileio import atomic_write_bytes, read_toml
from ..schema import check_table, number, number_list, require_table, string
from ..estimation.config import EstimatorConfig
from ..model.params import RobotParams
from .lqr import LqrWeights, bryson_value

__all__ = ["ANTI_WINDUP_MODES", "LQR_DESIGN_SCHEMA", "LqrConfig", "load_lqr_config"]

ANTI_WINDUP_MODES: tuple[str, ...] = ("clamp", "none")
"""``clamp``: conditional integration (stop integrating into saturation); ``none``: always integrate."""


LQR_DESIGN_SCHEMA = {
    "name": string(required=True),
    "description": string(),
    "sample_rate": number("Hz", 1.0, 1e4, required=True),
    "speeds": number_list("m/s", 0.0, 100.0, min_len=2, required=True),
    "heading_min_speed": number("m/s", 0.0, 100.0, required=True),
    "drive_torque_limit": number("N m", 0.0, 1e6, low_open=True, required=True),
    "tilt_torque_limit": number("N m", 0.0, 1e6, low_open=True, required=True),
    "heading_error_limit_deg": number("deg", 0.0, 180.0, low_open=True),
    "anti_windup": string(ANTI_WINDUP_MODES),
}
"""The ``[design]`` table of an LQR design file (:mod:`spherectl.schema`); the cross-field rules
(a grid from 0, strictly increasing; heading_min_speed within it) are :class:`LqrConfig`'s."""


@dataclass(frozen=True)
class LqrConfig:
    """A scheduled-LQR design, as written in a TOML design file (``controllers/lqr_cruise.toml``).

    Attributes
    ----------
    name : str
    description : str
    sample_rate : float
        [Hz] of the controller, > 0.
    speeds : tuple of float
        [m/s] the design grid: starts at 0, strictly increasing, ends at the top speed.
    heading_min_speed : float
        [m/s] grid speeds below this are designed without the heading, >= 0 and <= the top speed.
    drive_torque_limit, tilt_torque_limit : float
        [N m] motor limits, finite and > 0.
    heading_error_limit_deg : float
        [deg] clip of the heading error fed back, in (0, 180].
    anti_windup : str
        One of :data:`ANTI_WINDUP_MODES`.
    estimator : EstimatorConfig or None
        The ``[estimator]`` and ``[sensors]`` tables of an output-feedback design; ``None`` for full state.
    weights : dict
        ``{"allowed_deviation": {...}, "allowed_input": {...}}`` (Bryson's rule,
        :meth:`~spherectl.control.lqr.LqrWeights.bryson`) or ``{"Q": [[...]], "R": [[...]]}`` (raw, SI).
    """

    name: str
    sample_rate: float
    speeds: tuple[float, ...]
    heading_min_speed: float
    drive_torque_limit: float
    tilt_torque_limit: float
    weights: dict
    heading_error_limit_deg: float = 180.0
    anti_windup: str = "clamp"
    description: str = ""
    estimator: EstimatorConfig | None = None

    def __post_init__(self) -> None:
        _finite_positive("sample_rate", self.sample_rate, "Hz")
        try:
            speeds = tuple(float(v) for v in self.speeds)
        except (TypeError, ValueError):
            raise ParameterError(f"speeds = {self.speeds!r} must be a list of numbers in m/s") from None
        if len(speeds) < 2 or speeds[0] != 0.0 or not all(b > a for a, b in zip(speeds, speeds[1:])) \
                or not all(math.isfinite(v) for v in speeds):
            raise ParameterError(f"speeds = {list(self.speeds)!r} is not allowed: the grid must start at 0 m/s "
                                 "(standstill), be strictly increasing and finite, with at least two speeds")
        object.__setattr__(self, "speeds", speeds)
        h = float(self.heading_min_speed)
        if not (0.0 <= h <= speeds[-1]):
            raise ParameterError(f"heading_min_speed = {self.heading_min_speed!r} m/s must lie in [0, top speed "
                                 f"{speeds[-1]:g}]")
        object.__setattr__(self, "heading_min_speed", h)
        for name in ("drive_torque_limit", "tilt_torque_limit"):
            object.__setattr__(self, name, _finite_positive(name, getattr(self, name), "N m"))
        lim = float(self.heading_error_limit_deg)
        if not (0.0 < lim <= 180.0):
            raise ParameterError(f"heading_error_limit_deg = {self.heading_error_limit_deg!r} must lie in (0, 180]")
        object.__setattr__(self, "heading_error_limit_deg", lim)
        if self.anti_windup not in ANTI_WINDUP_MODES:
            raise ParameterError(f"anti_windup = {self.anti_windup!r} is not one of {', '.join(ANTI_WINDUP_MODES)}"
                                 f"{did_you_mean(str(self.anti_windup), ANTI_WINDUP_MODES)}")
        w = dict(self.weights)
        bryson, raw = {"allowed_deviation", "allowed_input"}, {"Q", "R"}
        if set(w) not in (bryson, raw):
            raise ParameterError(f"[weights] has keys {sorted(w)}: give either allowed_deviation and allowed_input "
                                 "(Bryson's rule, physical units) or Q and R (raw, SI)")
        object.__setattr__(self, "weights", w)

    @property
    def sample_time(self) -> float:
        """[s] ``1 / sample_rate``."""
        return 1.0 / self.sample_rate

    @property
    def top_speed(self) -> float:
        """[m/s] the last grid speed."""
        return self.speeds[-1]

    def lqr_weights(self, params: RobotParams) -> LqrWeights:
        """The :class:`~spherectl.control.lqr.LqrWeights` for *params* (Bryson needs the shell radius)."""
        if "Q" in self.weights:
            return LqrWeights(self.weights["Q"], self.weights["R"])
        return LqrWeights.bryson(self.weights["allowed_deviation"], self.weights["allowed_input"],
                                 shell_radius=params.shell_radius)

    def to_mapping(self) -> dict:
        """The TOML tables of this design (inverse of :meth:`from_mapping`)."""
        design = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("weights", "estimator")}
        design["speeds"] = list(self.speeds)
        out = {"design": design, "weights": self.weights}
        if self.estimator is not None:
            est = self.estimator.to_dict()
            out["sensors"] = est.pop("sensors")
            out["estimator"] = est
        return out

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, source: str = "design file") -> "LqrConfig":
        """Build from the tables ``[design]`` and ``[weights]``; unknown keys raise with a suggestion."""
        tables = ("design", "weights", "sensors", "estimator")
        for key in data:
            if key not in tables:
                raise ParameterError(f"{source}: unknown table [{key}]{did_you_mean(key, tables)}; "
                                     "tables: [design], [weights], [sensors], [estimator]")
        if "design" not in data or "weights" not in data:
            raise ParameterError(f"{source} needs the tables [design] and [weights]")
        design = check_table(data["design"], LQR_DESIGN_SCHEMA, where=source, name="design")
        weights = require_table(data["weights"], "weights", source)
        for key, value in weights.items():
            if key in ("allowed_deviation", "allowed_input"):
                table_ = require_table(value, f"weights.{key}", source)
                for k, v in table_.items():
                    if not (v == "inf" or isinstance(v, (int, float)) and not isinstance(v, bool)):
                        raise ParameterError(f"{source}: [weights.{key}] {k} = {v!r} must be a number > 0 "
                                             "(or \"inf\" for no weight)")
                    bryson_value(f"{source}: [weights.{key}] {k}", v, allow_inf=key == "allowed_deviation")
            elif key in ("Q", "R"):
                if not (isinstance(value, list) and value and all(
                        isinstance(row, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                      and math.isfinite(x) for x in row) for row in value)):
                    raise ParameterError(f"{source}: [weights] {key} = {value!r} must be a square matrix, a list "
                                         "of rows of finite numbers")
        estimator = EstimatorConfig.from_tables(data.get("estimator"), data.get("sensors"), source=source)
        try:
            return cls(weights=weights, estimator=estimator, **design)
        except ParameterError as exc:
            raise ParameterError(f"{source}: {exc}") from None

    def save_toml(self, path: str | Path) -> Path:
        """Write this design as TOML (atomically)."""
        data = self.to_mapping()
        dev = data["weights"].get("allowed_deviation")
        if dev is not None:  # TOML's own inf (tomllib reads it back as float("inf"))
            data["weights"]["allowed_deviation"] = {k: (math.inf if math.isinf(float(v)) else v) for k, v in dev.items()}
        return atomic_write_bytes(Path(path), tomli_w.dumps(data).encode())


def load_lqr_config(path: str | Path) -> LqrConfig:
    """Read a TOML design file (see ``controllers/lqr_cruise.toml``)."""
    path = Path(path)
    data = read_toml(path, "design file", ParameterError)
    return LqrConfig.from_mapping(data, source=f"design file {path.name}")



def _finite_positive(name: str, value, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r} must be a number in {unit}") from None
    if isinstance(value, bool) or not (math.isfinite(v) and v > 0):
        raise ParameterError(f"{name} = {value!r} {unit} is not allowed: it must be a finite number > 0")
    return v
