"""Execute: carry out the chosen grasp.

``dryrun`` plans the motion (approach above the centroid, open wider than d,
descend to the grasp plane with the closing direction along the chosen line,
close) and checks that the open fingers clear the hull on the way down; it moves
nothing.  ``mujoco`` runs the same plan in a physics engine (softgrasp.hardware.mujoco.hand).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from shapely.geometry import Point, Polygon

__all__ = ["GraspPlan", "plan_grasp"]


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
    ExecuteConfig (tip_radius_mm, open_margin_mm, clearance_mm, lift_mm).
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
