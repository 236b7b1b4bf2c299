"""A batch study's results on disk: the append-only record file and the summary.

Records
-------
``records.jsonl`` holds one JSON object per line, one line per finished sample::

    {"index": 17, "parameters": {"pendulum_mass": 14.2}, "status": "ok",
     "figures": {"onset_speed": 0.0712}, "error": null, "elapsed_s": 0.004}

``status`` is ``"ok"``, ``"failed"`` (the task raised: ``error`` says what) or ``"invalid"``
(the sample's parameters are not a valid robot). Every record is written by one process (the
study's driver) with a single ``write`` of the whole line to a file opened for appending, then
``fsync``: a record on disk is a finished sample. A crash can leave at most the last line
incomplete; :meth:`RecordFile.recover` cuts such a tail off (that sample runs again), so a
resumed study has every sample exactly once. A damaged line anywhere else, a duplicate index or
an unknown index is an error, never silently dropped.

Summary and plots
-----------------
:func:`summarise` gives the counts by status, the distribution of every figure (numbers:
mean, deviation, quantiles; booleans: the probability that it holds, among the evaluated
samples and among all, with a 95 % Wilson interval; text: counts), the parameter ranges, the
commonest errors and the worst samples. :func:`write_summary` writes it atomically.
:func:`spherectl.studies.plots.plot_study` draws histograms of the figures, a scatter matrix of
the figures against the parameters and the failure region (parameter pairs coloured by outcome),
as PNGs and as an interactive page.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections import Counter
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ..fileio import atomic_write_json
from .study import Study, StudyError

__all__ = [
    "RecordFile",
    "RECORD_STATUSES",
    "summarise",
    "write_summary",
    "read_records",
    "records_csv",
]

RECORD_STATUSES: tuple[str, ...] = ("ok", "failed", "invalid")


class RecordFile:
    """The append-only, line-per-record result file of a study (see the module docstring).

    Parameters
    ----------
    path : str or Path
    fsync : bool
        Flush every record to the disk before the next (a record then survives a power cut, not
        only a crash of the process).
    """

    def __init__(self, path: str | Path, *, fsync: bool = True):
        self.path = Path(path)
        self.fsync = fsync
        self._fd: int | None = None

    def recover(self) -> list[dict]:
        """Read every complete record, cutting off an incomplete last line (see the module docstring).

        Raises
        ------
        StudyError
            A damaged line before the last, or an index recorded twice.
        """
        if not self.path.exists():
            return []
        data = self.path.read_bytes()
        records, seen, good_end = [], set(), 0
        lines = data.split(b"\n")
        for number, line in enumerate(lines[:-1], start=1):  # the piece after the last newline is a torn tail
            try:
                record = json.loads(line)
                _check_record(record)
            except (ValueError, KeyError, TypeError) as exc:
                if number == len(lines) - 1 and not lines[-1]:
                    break  # the last complete-looking line does not parse: torn too
                raise StudyError(f"{self.path}: line {number} is not a valid record ({exc}); the file was damaged "
                                 "outside this program: repair or remove that line, then resume") from None
            if record["index"] in seen:
                raise StudyError(f"{self.path}: sample {record['index']} is recorded twice (line {number}); "
                                 "was the study run twice at once into the same folder?")
            seen.add(record["index"])
            records.append(record)
            good_end += len(line) + 1
        if good_end != len(data):
            with open(self.path, "r+b") as f:
                f.truncate(good_end)
                os.fsync(f.fileno())
        return records

    def open(self) -> None:
        """Open for appending (creating the file)."""
        if self._fd is None:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)

    def append(self, record: dict) -> None:
        """Write one record as one line with a single ``write`` (then ``fsync``)."""
        _check_record(record)
        data = (json.dumps(record, sort_keys=True, allow_nan=False, separators=(",", ":")) + "\n").encode()
        self.open()
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        if self.fsync:
            os.fsync(self._fd)

    def close(self) -> None:
        """Close the file."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def read_records(out_dir: str | Path) -> list[dict]:
    """The complete records of the study in *out_dir*, sorted by index (read only)."""
    path = Path(out_dir) / "records.jsonl"
    if not path.exists():
        raise StudyError(f"{out_dir}: no records.jsonl (has a study been run into this folder?)")
    records = []
    for line in path.read_bytes().split(b"\n")[:-1]:
        try:
            records.append(json.loads(line))
        except ValueError:
            continue
    return sorted(records, key=lambda r: r["index"])


# ====================================================================== summary
def summarise(study: Study, records: Iterable[dict]) -> dict:
    """The summary of *records* (see the module docstring).

    Parameters
    ----------
    study : Study
    records : iterable of dict

    Returns
    -------
    dict
        ``counts``, ``figures``, ``parameters``, ``errors``, ``worst`` and the study's identity.
    """
    records = sorted(records, key=lambda r: r["index"])
    counts = Counter(r["status"] for r in records)
    names: list[str] = []
    for r in records:
        for k in r["figures"]:
            if k not in names:
                names.append(k)
    n_all = len(records)
    figures = {}
    for name in names:
        values = [r["figures"].get(name) for r in records if r["status"] == "ok"]
        figures[name] = _distribution(values, n_all)
        if name in study.figure_units:
            figures[name]["meaning"] = study.figure_units[name]
    parameters = {}
    for axis in study.axes:
        vals = np.array([r["parameters"][axis] for r in records], dtype=float)
        parameters[axis] = ({"min": float(vals.min()), "max": float(vals.max()), "mean": float(vals.mean())}
                            if vals.size else {})
    errors = Counter(r["error"] for r in records if r["status"] != "ok" and r.get("error"))
    worst = None
    if study.rank_by is not None:
        ranked = [r for r in records if r["status"] == "ok" and _is_number(r["figures"].get(study.rank_by))]
        ranked.sort(key=lambda r: r["figures"][study.rank_by], reverse=study.worst == "highest")
        worst = {"rank_by": study.rank_by, "worst": study.worst,
                 "samples": [{"index": r["index"], "parameters": r["parameters"],
                              study.rank_by: r["figures"][study.rank_by]} for r in ranked[:study.worst_count]]}
    return {"study": study.name, "fingerprint": study.fingerprint, "task": study.task, "samples": study.n_samples,
            "finished": n_all, "counts": {s: counts.get(s, 0) for s in RECORD_STATUSES},
            "figures": figures, "parameters": parameters,
            "errors": [{"error": e, "count": c} for e, c in errors.most_common(10)], "worst": worst}


def write_summary(summary: dict, out_dir: str | Path) -> Path:
    """Write *summary* as ``summary.json`` in *out_dir* (a temporary file renamed into place)."""
    return atomic_write_json(Path(out_dir) / "summary.json", summary, indent=2, durable=True)


def records_csv(study: Study, records: Iterable[dict]) -> str:
    """The records as CSV: index, status, the parameters, the figures, the error."""
    records = sorted(records, key=lambda r: r["index"])
    names: list[str] = []
    for r in records:
        names.extend(k for k in r["figures"] if k not in names)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["index", "status", *study.axes, *names, "error"])
    for r in records:
        w.writerow([r["index"], r["status"], *[repr(r["parameters"][a]) for a in study.axes],
                    *["" if r["figures"].get(n) is None else (repr(r["figures"][n]) if isinstance(r["figures"][n], float)
                                                              else r["figures"][n]) for n in names],
                    r.get("error") or ""])
    return buf.getvalue()


# ====================================================================== helpers
def _check_record(record: Any) -> None:
    if not isinstance(record, dict):
        raise TypeError("a record must be an object")
    for key in ("index", "parameters", "status", "figures"):
        if key not in record:
            raise KeyError(f"record without {key!r}")
    if isinstance(record["index"], bool) or not isinstance(record["index"], int):
        raise TypeError(f"index {record['index']!r} is not an integer")
    if record["status"] not in RECORD_STATUSES:
        raise ValueError(f"status {record['status']!r} is not one of {RECORD_STATUSES}")


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _distribution(values: list, n_all: int) -> dict:
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        true = sum(present)
        return {"kind": "boolean", "evaluated": len(present), "true": int(true),
                "probability": true / len(present), "ci95": list(_wilson(true, len(present))),
                "probability_all_samples": true / n_all if n_all else None,
                "ci95_all_samples": list(_wilson(true, n_all)) if n_all else None}
    if present and all(_is_number(v) for v in present):
        arr = np.array(present, dtype=float)
        q = np.quantile(arr, [0.05, 0.25, 0.5, 0.75, 0.95])
        return {"kind": "number", "count": int(arr.size), "missing": len(values) - len(present),
                "mean": float(arr.mean()), "std": float(arr.std(ddof=1)) if arr.size > 1 else 0.0,
                "min": float(arr.min()), "p05": float(q[0]), "p25": float(q[1]), "median": float(q[2]),
                "p75": float(q[3]), "p95": float(q[4]), "max": float(arr.max())}
    counts = Counter(str(v) for v in values)
    return {"kind": "text", "counts": dict(counts.most_common())}


def _wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))
