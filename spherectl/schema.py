"""Declarative schemas of the tables in spherectl's TOML files, checked at load, before any work.

A schema is a mapping ``key -> Field``; :func:`check_table` checks a table against it -- unknown
keys (with a "did you mean"), missing required keys, each value's type, range and size -- and
returns the values converted (numbers to ``float``, lists to tuples). Every failure is one
:class:`~spherectl.exceptions.ParameterError` line naming the file, the key, the value and what is
allowed. Cross-field rules (a pendulum inside its shell, a grid that starts at 0, a solver that
fits the route) stay in the classes that own them; this module holds the per-field ones.

Why hand-written rather than pydantic v2 or msgspec: both are well kept, but their errors are
multi-line reports in their own words ("Input should be a valid number, unable to parse string
as a number [type=float_parsing, ...]"), pydantic's lax mode coerces ``"01"`` to 1 and ``True`` to
1 unless every model is strict, and neither knows units or the "set SPHERECTL_MAX_... to raise it"
bounds; the schema language needed here -- a number with a unit and an interval, a string from a
list, a bounded list of either, a table -- is about a hundred lines, each message written once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from .bounds import check_bound
from .exceptions import ParameterError, did_you_mean

__all__ = ["Field", "number", "integer", "string", "boolean", "number_list", "string_list", "table",
           "check_table", "require_table"]


@dataclass(frozen=True)
class Field:
    """One key of a table: its *kind* (``number``, ``integer``, ``string``, ``boolean``,
    ``number_list``, ``string_list``, ``table``), unit, interval, choices, size and whether it is
    *required*. Build them with :func:`number`, :func:`string`, ... ."""

    kind: str
    unit: str = ""
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] | None = None
    min_len: int = 0
    required: bool = False
    allow_inf: bool = False

    def interval(self) -> str:
        """What is allowed, in words: ``"in (0, 1e+06] N m"``."""
        lo = "(" if self.low_open else "["
        hi = ")" if self.high_open else "]"
        unit = f" {self.unit}" if self.unit else ""
        return f"in {lo}{self.low:g}, {self.high:g}{hi}{unit}"


def number(unit: str = "", low: float = -math.inf, high: float = math.inf, *, low_open: bool = False,
           high_open: bool = False, required: bool = False, allow_inf: bool = False) -> Field:
    """A finite real number in the interval (an integer is accepted; a boolean or string is not)."""
    return Field("number", unit, low, high, low_open, high_open, required=required, allow_inf=allow_inf)


def integer(low: float = -math.inf, high: float = math.inf, *, required: bool = False, unit: str = "") -> Field:
    """An integer in ``[low, high]``."""
    return Field("integer", unit, low, high, required=required)


def string(choices=None, *, required: bool = False) -> Field:
    """A string (one of *choices* when given)."""
    return Field("string", choices=None if choices is None else tuple(choices), required=required)


def boolean(*, required: bool = False) -> Field:
    """``true`` or ``false``."""
    return Field("boolean", required=required)


def number_list(unit: str = "", low: float = -math.inf, high: float = math.inf, *, min_len: int = 0,
                required: bool = False) -> Field:
    """A list of finite numbers in ``[low, high]``, at least *min_len* long (and within the ``points`` bound)."""
    return Field("number_list", unit, low, high, min_len=min_len, required=required)


def string_list(choices=None, *, required: bool = False) -> Field:
    """A list of strings (each one of *choices* when given)."""
    return Field("string_list", choices=None if choices is None else tuple(choices), required=required)


def table(*, required: bool = False) -> Field:
    """A TOML table (its keys are checked by whoever owns it)."""
    return Field("table", required=required)


def require_table(value: Any, name: str, where: str) -> dict:
    """*value* as a dict, or a one-line error saying ``[name]`` must be a table."""
    if not isinstance(value, Mapping):
        raise ParameterError(f"{where}: {name} = {value!r} must be a table ([{name}] with key = value lines)")
    return dict(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_number(f: Field, value: Any, label: str) -> float:
    if f.allow_inf and value in ("inf", math.inf):
        return math.inf
    if not _is_number(value):
        extra = ' or "inf"' if f.allow_inf else ""
        raise ParameterError(f"{label} = {value!r} is a {type(value).__name__}; it must be a number{extra} "
                             f"{f.interval()}")
    v = float(value)
    if math.isinf(v) and f.allow_inf and v > 0:
        return v
    if not math.isfinite(v):
        raise ParameterError(f"{label} = {value!r} is not allowed: it must be a finite number {f.interval()}")
    below = v <= f.low if f.low_open else v < f.low
    above = v >= f.high if f.high_open else v > f.high
    if below or above:
        unit = f" {f.unit}" if f.unit else ""
        raise ParameterError(f"{label} = {value!r}{unit} is not allowed: it must lie {f.interval()}")
    return v


def _check_value(f: Field, value: Any, label: str) -> Any:
    if f.kind == "number":
        return _check_number(f, value, label)
    if f.kind == "integer":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(f"{label} = {value!r} is a {type(value).__name__}; it must be an integer "
                                 f"{f.interval()}")
        if not f.low <= value <= f.high:
            raise ParameterError(f"{label} = {value!r} is not allowed: it must be an integer {f.interval()}")
        return value
    if f.kind == "string":
        if not isinstance(value, str):
            raise ParameterError(f"{label} = {value!r} is a {type(value).__name__}; it must be a string"
                                 + (f", one of {', '.join(f.choices)}" if f.choices else ""))
        if f.choices is not None and value not in f.choices:
            raise ParameterError(f"{label} = {value!r} is not one of {', '.join(f.choices)}"
                                 f"{did_you_mean(value, f.choices)}")
        return value
    if f.kind == "boolean":
        if not isinstance(value, bool):
            raise ParameterError(f"{label} = {value!r} must be true or false")
        return value
    if f.kind in ("number_list", "string_list"):
        what = "numbers" if f.kind == "number_list" else "strings"
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"{label} = {value!r} is a {type(value).__name__}; it must be a list of {what}, "
                                 f"e.g. {label.rsplit(' ', 1)[-1]} = [...]")
        if len(value) < f.min_len:
            raise ParameterError(f"{label} = {list(value)!r} has {len(value)} entries; it needs at least {f.min_len}")
        check_bound("points", len(value), f"{label}: the list's length")
        item = Field("number" if f.kind == "number_list" else "string", f.unit, f.low, f.high, f.low_open,
                     f.high_open, f.choices)
        return tuple(_check_value(item, v, f"{label}[{i}]") for i, v in enumerate(value))
    if f.kind == "table":
        if not isinstance(value, Mapping):
            raise ParameterError(f"{label} = {value!r} is a {type(value).__name__}; it must be a table")
        return dict(value)
    raise AssertionError(f"unknown field kind {f.kind!r}")  # a schema bug, not user input


def check_table(data: Any, schema: Mapping[str, Field], *, where: str, name: str = "", noun: str = "setting") -> dict:
    """Check the table *data* against *schema*; return the present keys' converted values.

    *where* names the file (``"design file lqr_cruise.toml"``), *name* the table (``"design"``,
    empty for the top level), *noun* what a key is (``"is not a setting"``, ``"is not a limit"``);
    messages read ``"<where>: [name] key = value ..."``.
    """
    prefix = f"[{name}] " if name else ""
    if not isinstance(data, Mapping):
        raise ParameterError(f"{where}: {name or 'the file'} = {data!r} must be a table ([{name}] with key = value "
                             "lines)")
    for key in data:
        if key not in schema:
            raise ParameterError(f"{where}: {prefix}{key!r} is not a {noun}{did_you_mean(str(key), schema)}; "
                                 f"{noun}s: {', '.join(schema)}")
    missing = [k for k, f in schema.items() if f.required and k not in data]
    tables = [k for k in missing if schema[k].kind == "table"]
    if tables:
        raise ParameterError(f"{where}: the [{name + '.' if name else ''}{tables[0]}] table is missing")
    if missing:
        raise ParameterError(f"{where}: {prefix.strip() or 'the file'} is missing {', '.join(missing)}")
    return {key: _check_value(schema[key], value, f"{where}: {prefix}{key}") for key, value in data.items()}
