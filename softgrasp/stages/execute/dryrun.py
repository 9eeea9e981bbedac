"""``execute=dryrun``: plan the grasp and check it; move nothing."""

from __future__ import annotations

from dataclasses import dataclass

from softgrasp.stages.base import RunContext, register
from softgrasp.stages.execute.plan import Execution, ExecuteStage

__all__ = ["DryRunExecute"]


@register("execute", "dryrun")
@dataclass
class DryRunExecute(ExecuteStage):
    """The plan and its check: the open fingers must miss the hull on the way down (mm)."""

    tip_radius_mm: float = 9.0  # fingertip sphere radius
    open_margin_mm: float = 15.0  # each finger opens this far beyond its contact
    clearance_mm: float = 30.0  # height above the object's top for the approach
    lift_mm: float = 50.0  # lift after closing
    max_aperture_mm: float = 150.0  # widest the hand opens (tip surface to tip surface)

    def __post_init__(self) -> None:
        self.check_geometry()

    def __call__(self, x, ctx: RunContext) -> Execution:
        grasp = self.grasp_of(x)
        plan = grasp.plan_with(self, ctx)
        reason = ("dry run: the plan is feasible" if plan.approach_clear
                  else "dry run: the open fingers would hit the hull on the way down")
        return Execution(source=grasp, backend="dryrun", plan=plan, tip_radius_mm=float(self.tip_radius_mm),
                         outcome={"simulated": False, "success": bool(plan.approach_clear), "reason": reason})
