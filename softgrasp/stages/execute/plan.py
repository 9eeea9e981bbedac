"""The grasp's motion plan, what every execute stage shares, and the ``Execution`` it returns.

The plan: approach above the centroid, open wider than d, descend to the grasp plane with the
closing direction along the chosen line, close, lift; the open fingers must clear the hull
on the way down.  ``execute=dryrun`` stops there; ``execute=mujoco`` runs it in a physics
engine (softgrasp.hardware.mujoco.hand).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from shapely.geometry import Point, Polygon

from softgrasp.errors import ConfigError, StageError
from softgrasp.stages.base import RunContext, RunStage, upstream

__all__ = ["GraspPlan", "plan_grasp", "Execution", "ExecuteStage"]


@dataclass
class GraspPlan:
    closing_deg: float  # world direction of the closing line, CCW from +x
    aperture_mm: float  # finger opening between tip centres for the descent
    approach_mm: np.ndarray  # (3,) hand position above the centroid
    grasp_mm: np.ndarray  # (3,) hand position at the grasp plane
    tip_targets_mm: np.ndarray  # (2, 2) where the tip centres close to
    tips_open_mm: np.ndarray  # (2, 2) tip centres during the descent
    approach_clear: bool  # the open fingers miss the hull on the way down
    waypoints: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"closing_deg": self.closing_deg, "tip_centre_opening_mm": self.aperture_mm,
                "approach_mm": self.approach_mm.tolist(), "grasp_mm": self.grasp_mm.tolist(),
                "tip_targets_mm": self.tip_targets_mm.tolist(), "tips_open_mm": self.tips_open_mm.tolist(),
                "approach_clear": self.approach_clear, "waypoints": self.waypoints}


def plan_grasp(contacts: np.ndarray, normals_in: np.ndarray, hull: Polygon, grasp_z_mm: float, top_z_mm: float,
               cfg) -> GraspPlan:
    """The motion for contacts (2, 2) mm with their inward normals (2, 2).

    The tip centres sit a tip radius out along each contact's normal, so the contact
    points themselves fall on the planned line (docs/physics.md).  ``cfg`` is an
    execute stage (tip_radius_mm, open_margin_mm, clearance_mm, lift_mm).
    """
    c1, c2 = np.asarray(contacts, float)
    n1, n2 = np.asarray(normals_in, float)
    mid = 0.5 * (c1 + c2)
    u = (c1 - c2) / max(np.linalg.norm(c1 - c2), 1e-9)
    r, margin = float(cfg.tip_radius_mm), float(cfg.open_margin_mm)
    targets = np.stack([c1 - r * n1, c2 - r * n2])
    tips_open = targets + margin * np.stack([u, -u])  # opened along the closing line
    aperture = float(np.linalg.norm(tips_open[0] - tips_open[1]))  # between tip centres
    clear = all(hull.distance(Point(*t)) >= r for t in tips_open)
    approach = np.array([*mid, top_z_mm + float(cfg.clearance_mm)])
    grasp = np.array([*mid, grasp_z_mm])
    closing = float(np.rad2deg(np.arctan2(u[1], u[0])) % 180.0)
    wps = [
        {"name": "approach", "hand_mm": approach.tolist(), "tip_centre_opening_mm": aperture},
        {"name": "open", "hand_mm": approach.tolist(), "tip_centre_opening_mm": aperture},
        {"name": "descend", "hand_mm": grasp.tolist(), "tip_centre_opening_mm": aperture},
        {"name": "close", "hand_mm": grasp.tolist(), "tip_centre_opening_mm": float(np.linalg.norm(targets[0] - targets[1]))},
        {"name": "lift", "hand_mm": (grasp + [0, 0, float(cfg.lift_mm)]).tolist(),
         "tip_centre_opening_mm": float(np.linalg.norm(targets[0] - targets[1]))},
    ]
    return GraspPlan(closing, aperture, approach, grasp, targets, tips_open, bool(clear), wps)


@dataclass
class Execution:
    """What an execute stage did with the chosen grasp (``source``): the plan and the outcome.

    outcome: the backend's JSON-safe report (``success``, ``reason``, and with MuJoCo lift,
    slip, rotation, forces, Ferrari–Canny ε ...); trace: the simulation's frames for the
    recording (mm, s), or None.
    """

    source: Any  # the Grasp it executed
    backend: str
    plan: GraspPlan
    outcome: dict
    requested_backend: str | None = None  # set when the run fell back to another backend
    trace: list[dict] | None = None
    trace_object_mm: np.ndarray | None = None  # the object's outline in its own frame, for the trace
    trace_height_mm: float | None = None
    tip_radius_mm: float = 9.0


class ExecuteStage(RunStage):
    """Base of the execute stages: the hand's geometry decides which grasps are feasible.

    Subclasses are dataclasses with at least ``tip_radius_mm``, ``open_margin_mm``,
    ``clearance_mm``, ``lift_mm`` and ``max_aperture_mm`` (mm).
    """

    name = "execute"
    tip_radius_mm: float
    open_margin_mm: float
    clearance_mm: float
    lift_mm: float
    max_aperture_mm: float

    def check_geometry(self) -> None:
        for key in ("open_margin_mm", "tip_radius_mm", "clearance_mm", "lift_mm", "max_aperture_mm"):
            v = float(getattr(self, key))
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(key, f"must be a finite number >= 0, got {getattr(self, key)!r}")

    def plan(self, contacts: np.ndarray, normals_in: np.ndarray, hull: Polygon, z_mm: float,
             top_mm: float) -> GraspPlan:
        return plan_grasp(contacts, normals_in, hull, z_mm, top_mm, self)

    def feasible(self, contacts: np.ndarray, normals_in: np.ndarray, hull: Polygon, z_mm: float,
                 top_mm: float) -> bool:
        """Can the hand carry out a grasp at these contacts: wide enough, and a clear way down?"""
        plan = self.plan(contacts, normals_in, hull, z_mm, top_mm)
        # max_aperture_mm is between the tip surfaces, as the MuJoCo hand counts it
        gap = plan.aperture_mm - 2.0 * float(self.tip_radius_mm)
        return plan.approach_clear and gap <= float(self.max_aperture_mm)

    def grasp_of(self, x):
        """The chosen grasp: ``x`` or the nearest one up its chain."""
        from softgrasp.stages.grasp_score import Grasp

        grasp = upstream(x, Grasp)
        if grasp is None:
            raise StageError(self.name, "no grasp before the execute stage in pipeline.stages")
        return grasp

    def __call__(self, x, ctx: RunContext) -> Execution:  # pragma: no cover - the protocol
        raise NotImplementedError
