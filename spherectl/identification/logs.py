"""Measured logs: a TOML mapping from a logger's columns to model signals (issue 15 item 3).

A log mapping file says how to read any robot's logger output without editing it::

    [log]
    file = "steering_static_stand_response.csv"   # CSV (header row) or NPZ, relative to this file
    time = "steer_timestamp"                       # the time column
    time_unit = "s"                                # s | ms | us | ns
    time_origin = "file"                           # file (as written) | first (first sample = 0)
    experiment = "stand"                           # stand (shell held) | ground

    [signals.tilt]                                 # model signal <- column
    column = "pend_angle"
    sign = 1.0                                     # model = sign * column + offset [model unit]
    offset = 0.0
    wrap = false                                   # wrap to (-pi, pi] after sign and offset
    unwrap = false                                 # remove 2 pi jumps (a wrapped heading)

    [[segments]]                                   # by time [s, on the time axis above] ...
    start = 9.2
    end = 14.5

    [release]                                      # ... or found by the release detector
    signal = "tilt"
    start = "first_extremum"                       # onset | first_extremum
    still_rate = 0.05                              # [unit/s] below this the signal is still
    still_time = 0.5                               # [s] still this long before a release / at its end
    min_amplitude = 0.2                            # [unit] smaller motions are not releases
    max_duration = 10.0                            # [s]

Signals (:data:`SIGNALS`): the stand's ``drive_angle, tilt`` [rad] and their rates; on the ground
also ``lean`` (the ball's roll about its forward direction), ``heading``, ``spin`` (about the axle) and
``pendulum_pitch`` [rad] with their rates [rad/s] (the analysis chart's variables, docs/model.md).
Every error names the field, the value and what is allowed.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..exceptions import ParameterError, did_you_mean
from ..fileio import read_toml
from ..schema import boolean, check_table, number, require_table, string

__all__ = ["SIGNALS", "TIME_UNITS", "SignalMap", "ReleaseDetector", "LogMapping", "Log", "Segment",
           "load_log_mapping", "read_log", "detect_releases", "resample"]

_STAND = ("drive_angle", "tilt", "drive_rate", "tilt_rate")
_GROUND = ("lean", "heading", "spin", "pendulum_pitch", "tilt", "lean_rate", "heading_rate", "spin_rate",
           "pendulum_pitch_rate", "tilt_rate", "drive_angle", "drive_rate")
SIGNALS: dict[str, tuple[str, ...]] = {"stand": _STAND, "ground": _GROUND}
"""The model signals a log may map, by experiment."""

TIME_UNITS: dict[str, float] = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}

_LOG = {"file": string(required=True), "format": string(("csv", "npz")), "time": string(required=True),
        "time_unit": string(tuple(TIME_UNITS)), "time_origin": string(("file", "first")),
        "experiment": string(tuple(SIGNALS), required=True)}
_SIGNAL = {"column": string(required=True), "sign": number(), "offset": number("rad"), "wrap": boolean(),
           "unwrap": boolean()}
_SEGMENT = {"start": number("s", required=True), "end": number("s", required=True)}
_RELEASE = {"signal": string(required=True), "start": string(("onset", "first_extremum")),
            "still_rate": number("1/s", 0.0, low_open=True), "still_time": number("s", 0.0, low_open=True),
            "min_amplitude": number("", 0.0), "max_duration": number("s", 0.0, low_open=True)}


@dataclass(frozen=True)
class SignalMap:
    """``model = sign * column + offset``, then optional wrapping to (-pi, pi] or unwrapping."""

    column: str
    sign: float = 1.0
    offset: float = 0.0
    wrap: bool = False
    unwrap: bool = False

    def apply(self, raw: np.ndarray) -> np.ndarray:
        """The model signal of the raw column."""
        value = self.sign * np.asarray(raw, dtype=float) + self.offset
        if self.unwrap:
            value = np.unwrap(value)
        if self.wrap:
            value = np.angle(np.exp(1j * value))
        return value


@dataclass(frozen=True)
class ReleaseDetector:
    """The automatic release detector's settings (module docstring)."""

    signal: str
    start: str = "first_extremum"
    still_rate: float = 0.05
    still_time: float = 0.5
    min_amplitude: float = 0.2
    max_duration: float = 10.0


@dataclass(frozen=True)
class Segment:
    """A time window ``[start, end]`` [s] of a log."""

    start: float
    end: float


@dataclass(frozen=True)
class LogMapping:
    """A parsed log mapping file."""

    path: Path
    file: Path
    format: str
    time: str
    time_unit: str
    time_origin: str
    experiment: str
    signals: dict[str, SignalMap]
    segments: list[Segment] = field(default_factory=list)
    release: ReleaseDetector | None = None


@dataclass
class Log:
    """A read log: time [s] and model signals (SI, model sign conventions), plus its segments."""

    mapping: LogMapping
    t: np.ndarray
    signals: dict[str, np.ndarray]
    segments: list[Segment]

    def window(self, segment: Segment) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The samples inside *segment*."""
        m = (self.t >= segment.start) & (self.t <= segment.end)
        return self.t[m], {k: v[m] for k, v in self.signals.items()}


def load_log_mapping(path: str | Path) -> LogMapping:
    """Read and check a log mapping TOML (module docstring)."""
    path = Path(path)
    where = f"log mapping {path}"
    data = read_toml(path, "log mapping", ParameterError)
    allowed = ("log", "signals", "segments", "release")
    for key in data:
        if key not in allowed:
            raise ParameterError(f"{where}: {key!r} is not a table of a log mapping{did_you_mean(key, allowed)}; "
                                 f"tables: {', '.join(allowed)}")
    log = check_table(require_table(data.get("log"), "log", where), _LOG, where=where, name="log")
    experiment = log["experiment"]
    file = (path.parent / log["file"]).resolve()
    fmt = log.get("format") or file.suffix.lstrip(".").lower()
    if "format" not in log and fmt in ("tsv", "txt", "dat"):  # delimited text by another name (the header tells)
        fmt = "csv"
    if fmt not in ("csv", "npz"):
        raise ParameterError(f"{where}: [log] format = {fmt!r} (from the file name) is not allowed: csv or npz")
    signals_table = require_table(data.get("signals"), "signals", where)
    if not signals_table:
        raise ParameterError(f"{where}: [signals] is empty; map at least one of {', '.join(SIGNALS[experiment])}")
    signals = {}
    for name, table in signals_table.items():
        if name not in SIGNALS[experiment]:
            raise ParameterError(f"{where}: [signals.{name}] is not a {experiment} signal"
                                 f"{did_you_mean(name, SIGNALS[experiment])}; allowed: {', '.join(SIGNALS[experiment])}")
        signals[name] = SignalMap(**check_table(table, _SIGNAL, where=where, name=f"signals.{name}"))
    segments = []
    raw_segments = data.get("segments", [])
    if not isinstance(raw_segments, list):
        raise ParameterError(f"{where}: segments = {raw_segments!r} must be an array of tables ([[segments]])")
    for i, seg in enumerate(raw_segments):
        s = check_table(seg, _SEGMENT, where=where, name=f"segments[{i}]")
        if not s["end"] > s["start"]:
            raise ParameterError(f"{where}: [segments[{i}]] end = {s['end']!r} s is not allowed: it must be > start "
                                 f"= {s['start']!r} s")
        segments.append(Segment(s["start"], s["end"]))
    release = None
    if "release" in data:
        r = check_table(data["release"], _RELEASE, where=where, name="release")
        if r["signal"] not in signals:
            raise ParameterError(f"{where}: [release] signal = {r['signal']!r} is not allowed: it must be a mapped "
                                 f"signal ({', '.join(signals)})")
        release = ReleaseDetector(**r)
    if not segments and release is None:
        raise ParameterError(f"{where}: give [[segments]] (start, end) or a [release] detector")
    return LogMapping(path, file, fmt, log["time"], log.get("time_unit", "s"), log.get("time_origin", "file"),
                      experiment, signals, segments, release)


def _header(path: Path) -> tuple[list[str], str]:
    """The column names of a CSV's first row (a byte-order mark, quotes and surrounding blanks
    removed) and its delimiter: the most frequent of comma, semicolon and tab in that row (blanks when
    there is none of them)."""
    with open(path, encoding="utf-8-sig", newline="") as f:
        first = f.readline()
    counts = {d: first.count(d) for d in (",", ";", "\t")}
    delimiter = max(counts, key=counts.get) if max(counts.values()) > 0 else " "
    if delimiter == " ":
        return first.split(), delimiter
    row = next(csv.reader([first], delimiter=delimiter, skipinitialspace=True))
    return [name.strip() for name in row], delimiter


def _columns(mapping: LogMapping, needed: list[str]) -> dict[str, np.ndarray]:
    """The log's columns by name: every one of an NPZ; of a CSV the names of its header row (written
    as they are: any characters, any order) with the *needed* ones read as numbers (a field that is
    not a number, or empty, reads as NaN and its row is dropped later; other columns, text or not,
    are not read)."""
    where = f"log mapping {mapping.path}: [log] file = {mapping.file.name!r}"
    if not mapping.file.is_file():
        raise ParameterError(f"{where}: no such file ({mapping.file})")
    if mapping.format == "npz":
        with np.load(mapping.file) as z:
            return {k: np.asarray(z[k], dtype=float).ravel() for k in z.files}
    try:
        names, delimiter = _header(mapping.file)
    except (UnicodeDecodeError, StopIteration, csv.Error) as exc:
        raise ParameterError(f"{where}: not a text CSV with a header row of column names ({exc})") from None
    if not names:
        raise ParameterError(f"{where}: the first row holds no column names")
    index = {name: i for i, name in reversed(list(enumerate(names)))}  # a repeated name: its first column
    wanted = [n for n in dict.fromkeys(needed) if n in index]
    cols = {name: np.zeros(0) for name in names}
    if wanted:
        try:
            table = np.genfromtxt(mapping.file, delimiter=None if delimiter == " " else delimiter, skip_header=1,
                                  usecols=[index[n] for n in wanted], dtype=float, encoding="utf-8",
                                  invalid_raise=False, ndmin=2, autostrip=True)
        except ValueError as exc:
            raise ParameterError(f"{where}: its rows do not read as numbers ({exc})") from None
        if table.size and not np.isfinite(table).any():  # quoted numbers ("1.5"): the csv module reads them
            table = _csv_numbers(mapping.file, delimiter, [index[n] for n in wanted])
        for j, name in enumerate(wanted):
            cols[name] = np.asarray(table[:, j], dtype=float)
    return cols


def _csv_numbers(path: Path, delimiter: str, usecols: list[int]) -> np.ndarray:
    def number(text):
        try:
            return float(text)
        except ValueError:
            return math.nan

    rows = []
    with open(path, encoding="utf-8-sig", newline="") as f:
        reader = csv.reader(f, delimiter=delimiter, skipinitialspace=True)
        next(reader, None)
        for row in reader:
            rows.append([number(row[i]) if i < len(row) else math.nan for i in usecols])
    return np.array(rows, dtype=float).reshape(-1, len(usecols))


def read_log(mapping: LogMapping | str | Path) -> Log:
    """Read the log a mapping describes: time in seconds, each signal mapped; segments by time or
    by the release detector. Rows with a non-finite time or signal are dropped."""
    if not isinstance(mapping, LogMapping):
        mapping = load_log_mapping(mapping)
    cols = _columns(mapping, [mapping.time] + [s.column for s in mapping.signals.values()])
    where = f"log mapping {mapping.path}"
    for label, column in [("[log] time", mapping.time)] + [(f"[signals.{n}] column", s.column)
                                                            for n, s in mapping.signals.items()]:
        if column not in cols:
            raise ParameterError(f"{where}: {label} = {column!r} is not a column of {mapping.file.name}"
                                 f"{did_you_mean(column, list(cols))}; columns: {', '.join(cols)}")
    t = cols[mapping.time] * TIME_UNITS[mapping.time_unit]
    raw = {n: cols[s.column] for n, s in mapping.signals.items()}
    ok = np.isfinite(t) & np.all([np.isfinite(v) for v in raw.values()], axis=0)
    if np.count_nonzero(ok) < 2:
        raise ParameterError(f"{where}: [log] file = {mapping.file.name!r} has {np.count_nonzero(ok)} rows where the "
                             f"time column {mapping.time!r} and every mapped column are numbers; at least 2 are "
                             f"needed (the time in {mapping.time_unit}, the signals as numbers)")
    order = np.argsort(t[ok], kind="stable")
    t = t[ok][order]
    unique = np.concatenate([[True], np.diff(t) > 0])  # repeated time stamps: the first sample is kept
    order, t = order[unique], t[unique]
    if mapping.time_origin == "first":
        t = t - t[0]
    signals = {n: mapping.signals[n].apply(v[ok][order]) for n, v in raw.items()}
    log = Log(mapping, t, signals, list(mapping.segments))
    if mapping.release is not None and not mapping.segments:
        log.segments = detect_releases(t, signals[mapping.release.signal], mapping.release)
        if not log.segments:
            raise ParameterError(f"{where}: [release] found no release of {mapping.release.signal!r} (min_amplitude = "
                                 f"{mapping.release.min_amplitude:g}, still_rate = {mapping.release.still_rate:g}); "
                                 "lower them or give [[segments]]")
    return log


def _smooth_rate(t: np.ndarray, y: np.ndarray, window: float = 0.05) -> np.ndarray:
    rate = np.gradient(y, t)
    dt = float(np.median(np.diff(t)))
    n = max(1, int(round(window / dt)))
    return np.convolve(rate, np.ones(n) / n, mode="same")


def detect_releases(t: np.ndarray, y: np.ndarray, det: ReleaseDetector) -> list[Segment]:
    """Free motions of *y*: each starts after the signal was still for ``still_time`` (|rate| <
    ``still_rate``) and then moved by more than ``min_amplitude``; it starts at that onset (``onset``:
    a release from rest) or at the first turning point after it (``first_extremum``: a push by hand,
    let go at the top of the swing; where the hand held it there a while, at the last sample of that
    hold, within 2 % of ``min_amplitude``), and ends when the signal is still again for ``still_time`` (or
    after ``max_duration``)."""
    rate = np.abs(_smooth_rate(t, y))
    still = rate < det.still_rate
    segments: list[Segment] = []
    i, n = 0, len(t)
    since = None
    while i < n:
        if still[i]:
            since = t[i] if since is None else since
            i += 1
            continue
        if since is None or t[i] - since < det.still_time:
            since = None
            i += 1
            continue
        rest, onset = y[i - 1], i
        since = None
        # the end: still for still_time again
        j, quiet, quiet_index = onset, None, onset
        while j < n and t[j] - t[onset] < det.max_duration:
            if still[j]:
                if quiet is None:
                    quiet, quiet_index = t[j], j
                if t[j] - quiet >= det.still_time:
                    break
            else:
                quiet = None
            j += 1
        end_index = min(j, n - 1)
        window = slice(onset, end_index + 1)
        if np.max(np.abs(y[window] - rest)) < det.min_amplitude:
            i = max(quiet_index, onset + 1)  # a twitch: its quiet end may precede the real release
            continue
        start = onset
        if det.start == "first_extremum":
            # turning points of the signal smoothed over 0.03 s (at least 3 samples, whatever the rate), where
            # its slope changes sign; flat stretches (a quantised slow lift) take the sign before them
            n_smooth = max(3, int(round(0.03 / float(np.median(np.diff(t))))))
            slope = np.sign(np.diff(_moving_mean(y[window], n_smooth)))
            for k in range(1, slope.size):
                if slope[k] == 0:
                    slope[k] = slope[k - 1]
            turn = np.where(slope[1:] * slope[:-1] < 0)[0]
            big = [k + 1 for k in turn if abs(y[onset + k + 1] - rest) > 0.5 * det.min_amplitude]
            if big:
                start = onset + big[0]
            # held at the top by hand: the free swing starts where the signal leaves that value
            hold = 0.02 * det.min_amplitude
            while start + 1 < end_index and abs(y[start + 1] - y[start]) < hold and \
                    abs(y[start + 1] - y[onset + big[0] if big else start]) < hold:
                start += 1
        end_time = quiet if quiet is not None and t[end_index] - quiet >= det.still_time else t[end_index]
        if t[start] < end_time:  # (a motion whose only turning point lies in its still end is no free swing)
            segments.append(Segment(float(t[start]), float(end_time)))
        i = end_index + 1
    return segments


def _moving_mean(y: np.ndarray, n: int) -> np.ndarray:
    """Centred moving mean over *n* samples; near the ends over the samples there are (no zero padding)."""
    if len(y) <= n:
        return y
    kernel = np.ones(n)
    return np.convolve(y, kernel, mode="same") / np.convolve(np.ones(len(y)), kernel, mode="same")


def resample(t: np.ndarray, values: dict[str, np.ndarray], dt: float, start: float | None = None,
             end: float | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Linear interpolation of every signal onto the uniform grid ``start, start + dt, ... <= end``."""
    if not (math.isfinite(dt) and dt > 0):
        raise ParameterError(f"resampling step dt = {dt!r} s is not allowed: it must be a finite number > 0")
    start = float(t[0]) if start is None else start
    end = float(t[-1]) if end is None else end
    grid = start + dt * np.arange(int(math.floor((end - start) / dt + 1e-9)) + 1)
    return grid, {k: np.interp(grid, t, v) for k, v in values.items()}
