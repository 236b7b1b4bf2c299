"""What a report stage produces and what a run records of it: images, outputs, stages, records.

Kept apart from :mod:`spherectl.report.runner` (which runs the stages) and
:mod:`spherectl.report.stages` (which computes them), so that both can use these records.
"""

from __future__ import annotations

import base64
from dataclasses import dataclass, field
from typing import Callable

from ..display import html_table, one_line

__all__ = ["Image", "StageOutput", "Stage", "StageRecord", "ReportDisplay"]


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
        ``image/png``, ``image/gif``, or ``application/vnd.plotly.v1+json`` (a plotly figure: an
        interactive replay or plot, drawn by plotly.js in the page, written as ``.json``).
    """

    name: str
    title: str
    data: bytes = field(repr=False)
    mime: str = "image/png"

    @property
    def suffix(self) -> str:
        """File suffix for :attr:`mime`."""
        return {"image/gif": ".gif", "application/vnd.plotly.v1+json": ".json"}.get(self.mime, ".png")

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

    def __repr__(self) -> str:
        return one_line("StageRecord", name=self.name, status=self.status, passed=self.passed, cached=self.cached,
                        seconds=self.seconds, criteria=len(self.output.criteria) if self.output else 0,
                        images=len(self.output.images) if self.output else 0)

    def _repr_html_(self) -> str:
        rows = [(c["name"], _verdict(c), c["criterion"]) for c in (self.output.criteria if self.output else [])]
        title = f"stage {self.name}: {self.title} ({self.status}{', reused' if self.cached else ''})"
        return html_table(title, rows or [("-", self.reason or "no criteria", "")], ("criterion", "verdict", "what"))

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


def _verdict(c: dict) -> str:
    if c.get("not_applicable"):
        return f"not applicable: {c['not_applicable']}"
    return {True: "PASS", False: "FAIL", None: "compare"}[c["passed"]]


class ReportDisplay:
    """The short ``repr`` and the notebook table of a :class:`~spherectl.report.Report` (its
    ``records``, ``out`` and ``wall_seconds``)."""

    def __repr__(self) -> str:
        done = sum(r.status == "completed" for r in self.records)
        return one_line("Report", out=str(self.out), stages=f"{done} of {len(self.records)} completed",
                        passed=all(r.passed for r in self.records), reused=len([r for r in self.records if r.cached]),
                        wall_seconds=float(self.wall_seconds))

    def _repr_html_(self) -> str:
        rows = [(r.name, r.title, "FAILED" if r.status != "completed" else ("PASS" if r.passed else "FAIL"),
                 "reused" if r.cached else f"{r.seconds:.1f} s") for r in self.records]
        return html_table(f"spherectl report in {self.out}", rows, ("stage", "what", "verdict", "time"))
