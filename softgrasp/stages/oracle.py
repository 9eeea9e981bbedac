"""``pipeline=oracle``: the exact cross-section in place of capture and perception.

For checking the grasp criterion alone: the "hull" is the object's true cross-section and its
true corners are the real vertices.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from softgrasp.errors import ConfigError
from softgrasp.stages.base import RunContext, RunStage, register
from softgrasp.stages.edge_filter import Edges
from softgrasp.stages.hull import hull_of_shape

__all__ = ["OracleShape"]


@register("oracle", "exact")
@dataclass
class OracleShape(RunStage):
    """The object that ``object=`` describes, as the perception stages would ideally see it."""

    name = "oracle"
    needs_scene_object = True

    def __call__(self, _: Any, ctx: RunContext) -> Edges:
        obj = ctx.scene_object
        if obj is None:
            raise ConfigError("pipeline", "pipeline=oracle needs the object's shape (object=...)")
        ctx.truth = obj
        ctx.note("pipeline=oracle: the hull is the exact cross-section, its true corners real")
        return Edges(hull=hull_of_shape(obj.polygon, obj.centroid), is_real=obj.corners,
                     real_points=obj.corner_points())
