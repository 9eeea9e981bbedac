"""The run's result: every stage's typed result assembled into result.json (schema: docs/formats.md).

``RunResult.add`` files a stage's result by its type, so the pipeline never knows what a stage
reports; a type it does not know (a lab's inserted stage) adds nothing.
"""

from __future__ import annotations

import contextlib
import time
import uuid
from collections import defaultdict
from functools import singledispatchmethod
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np

from softgrasp.io.atomic import write_json
from softgrasp.stages.base import RunContext, View
from softgrasp.stages.capture import Views
from softgrasp.stages.checks import ViewConsistency
from softgrasp.stages.cones import Silhouettes
from softgrasp.stages.edge_filter import Edges
from softgrasp.stages.evaluate import Metrics
from softgrasp.stages.execute import Execution
from softgrasp.stages.grasp_score import Grasp

__all__ = ["RunResult", "softgrasp_version"]


def softgrasp_version() -> str:
    try:
        return version("softgrasp")
    except PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        return "0+unknown"


def _view_row(v: View, dataset_view: int | None) -> dict:
    """A view's row of result.json ``views`` (the scan angles filled in once known)."""
    row = {"view": v.index, **v.pose.to_dict(), "theta_s_deg": None, "theta_e_deg": None, "status": v.status,
           "error": v.error}
    if dataset_view is not None:
        # a replayed subset: which recorded view this is (a full replay's result.json stays
        # exactly the recording run's)
        row["dataset_view"] = dataset_view
    return row


class RunResult:
    """result.json being built: identity, one section per stage result, timings, notes, status."""

    def __init__(self, rerun_version: str):
        self.ms: dict[str, float] = defaultdict(float)
        self._t0 = time.perf_counter()
        self.data: dict = {
            "softgrasp_version": softgrasp_version(), "rerun_sdk_version": rerun_version, "status": "running",
            "error": None, "run_id": uuid.uuid4().hex, "object": None, "n": None, "k1": None, "k2": None,
            "seed": None, "views": [], "hull": None, "edges": None, "grasp": None, "execute": None,
            "metrics": {}, "timings_ms": self.ms, "notes": [],
        }
        self._rows: dict[int, dict] = {}

    @property
    def run_id(self) -> str:
        return self.data["run_id"]

    def identify(self, cfg, ctx: RunContext) -> None:
        """The run's identity from the config; ``notes`` is the context's list from now on."""
        self.data.update(object=str(cfg.object.name), n=int(cfg.n), k1=float(cfg.k1), k2=float(cfg.k2),
                         seed=int(cfg.seed), notes=ctx.notes)

    @contextlib.contextmanager
    def timed(self, stage: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.ms[stage] += 1e3 * (time.perf_counter() - t0)

    def finish(self, status: str, error: BaseException | None = None, message: str | None = None) -> None:
        self.data["status"] = status
        if error is not None:
            self.data["error"] = {"type": type(error).__name__, "message": message or str(error)}

    def write(self, run_dir: Path) -> dict:
        self.ms["total"] = 1e3 * (time.perf_counter() - self._t0)
        write_json(Path(run_dir) / "result.json", self.data)
        return self.data

    # ------------------------------------------------------------ by type
    @singledispatchmethod
    def add(self, x: Any, ctx: RunContext) -> None:
        """File a stage's result (a type not known here adds nothing)."""

    def add_view_rows(self, views: Views) -> None:
        ids = views.dataset_views or {}
        for v in views.views:
            row = _view_row(v, ids.get(v.index))
            self._rows[v.index] = row
            self.data["views"].append(row)

    @add.register
    def _(self, x: Views, ctx: RunContext) -> None:
        self.add_view_rows(x)
        if len(x.views) != x.n_asked:
            self.data["n"] = len(x.views)
        # a replayed dataset names its own object; a real rig's is unknown (object= only sets
        # what a simulation would render)
        self.data["object"] = ctx.truth.name if ctx.truth is not None else "unknown"

    @add.register
    def _(self, x: Silhouettes, ctx: RunContext) -> None:
        for v in x.views:
            row = self._rows[v.index]
            if v.status == "used":
                row.update(theta_s_deg=float(np.rad2deg(v.scan.theta_s)), theta_e_deg=float(np.rad2deg(v.scan.theta_e)),
                           status="used", scan_method=v.scan.method, arcs=len(v.scan.arcs_deg))
            elif v.status == "skipped" and v.image is not None:  # a view a per-view stage refused
                row.update(status="skipped", error=v.error)

    @add.register
    def _(self, x: ViewConsistency, ctx: RunContext) -> None:
        self.data["consistency"] = x.report
        for d in x.report.get("dropped_views", []):  # a view the checks left out (its silhouette alone disagreed)
            self._rows[d["view"]].update(status="dropped", error=f"checks: left out: {d['why']}")

    def add_partial(self, x: Any, ctx: RunContext) -> None:
        """What a failing stage had done (its exception's ``partial_result``): the views taken before
        an arm fault, the consistency report of views that do not support a hull."""
        if isinstance(x, Views):
            self.add_view_rows(x)
        else:
            self.add(x, ctx)

    @add.register
    def _(self, x: Edges, ctx: RunContext) -> None:
        if ctx.truth is not None and not ctx.truth.is_convex:
            ctx.note("the object is not convex: its concavities are invisible from outside, "
                     "so the hull is only an outer bound of the cross-section")
        h = x.hull
        self.data["hull"] = {"vertices_mm": h.vertices, "centroid_mm": h.centroid, "area_mm2": h.polygon.area,
                             "n_vertices": len(h.vertices)}
        self.data["edges"] = {"real_vertices_mm": x.real_points, "is_real": x.is_real,
                              "evidence": [e.to_dict() for e in x.evidence], "n_real": len(x.real_points)}
        if getattr(x, "anchoring", None) is not None:
            self.data["edges"]["anchoring"] = x.anchoring.to_dict()

    @add.register
    def _(self, x: Grasp, ctx: RunContext) -> None:
        self.data["grasp"] = x.choice.to_dict()

    @add.register
    def _(self, x: Execution, ctx: RunContext) -> None:
        self.data["execute"] = {"backend": x.backend, "plan": x.plan.to_dict(), **x.outcome}
        if x.requested_backend is not None:
            self.data["execute"]["requested_backend"] = x.requested_backend

    @add.register
    def _(self, x: Metrics, ctx: RunContext) -> None:
        self.data["metrics"] = x.values
        for view, errs in x.per_view.items():
            self._rows[view].update(errs)
