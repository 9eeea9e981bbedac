"""``checks=views``: does the hull rest on views that agree? Never a confident wrong answer.

A segmentation that does not fit the scene (a blue object under ``segment=redness``, clutter,
another renderer's shadows) still gives *some* arcs, and the wedges of a few still intersect:
a hull the views do not support.  After the hull this stage checks, and fails the run in one
line saying what it saw and what to try, when

* far fewer views gave a silhouette than were taken (``min_used_fraction``), or
* the cameras surround a region and the hull's centroid lies outside it: the silhouettes are
  not of one object in front of the cameras.

Either way it reports how consistent the views were (result.json ``consistency``): views
taken and used, the skip reasons with their counts, and where the hull lies.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from shapely.geometry import MultiPoint, Point

from softgrasp.errors import ConfigError, StageError
from softgrasp.stages.base import RunContext, RunStage, register, upstream
from softgrasp.stages.cones import Silhouettes
from softgrasp.stages.hull import Hull, describe_skips, skip_reasons

__all__ = ["ViewChecks", "ViewConsistency", "surround"]


@dataclass
class ViewConsistency:
    """How consistent the views were (``report``: result.json ``consistency``), and the hull checked."""

    report: dict
    source: Any = field(default=None, repr=False)


def surround(points: np.ndarray, p: np.ndarray) -> bool:
    """Do ``points`` (k, 2) surround ``p`` (2,): no gap of 180° or more between their directions seen from p?"""
    d = np.asarray(points, float) - np.asarray(p, float)
    if len(d) < 3:
        return False
    a = np.sort(np.arctan2(d[:, 1], d[:, 0]))
    gaps = np.diff(np.concatenate([a, a[:1] + 2 * np.pi]))
    return bool(gaps.max() < np.pi)


@register("checks", "views")
@dataclass
class ViewChecks(RunStage):
    """Fail a hull the views do not support (module docstring); report how consistent they were."""

    name = "checks"
    min_used_fraction: float = 0.5  # at least this share of the views taken must give a silhouette
    hull_inside_cameras: bool = True  # cameras that surround a region must see the object inside it

    def __post_init__(self) -> None:
        f = float(self.min_used_fraction)
        if not 0.0 <= f <= 1.0:
            raise ConfigError("min_used_fraction", f"is a fraction of the views, in [0, 1], got {f:g}")

    def __call__(self, x: Any, ctx: RunContext) -> ViewConsistency | None:
        hull, sil = upstream(x, Hull), upstream(x, Silhouettes)
        if hull is None or sil is None:  # nothing was seen (the oracle): nothing to check
            return None
        n, used = len(sil.views), len(sil.cones)
        cams = np.array([v.pose.as_tuple()[:2] for v in sil.used]).reshape(-1, 2)
        around = surround(cams, cams.mean(axis=0)) if len(cams) else False
        inside = bool(MultiPoint([tuple(c) for c in cams]).convex_hull.contains(Point(*hull.centroid))) \
            if around else None
        report = {"views_taken": n, "views_used": used, "used_fraction": used / n if n else 0.0,
                  "skipped": {why: len(views) for why, views in skip_reasons(sil)},
                  "cameras_surround": around, "hull_inside_cameras": inside,
                  "hull_centroid_from_cameras_mm": float(np.linalg.norm(hull.centroid - cams.mean(axis=0)))
                  if len(cams) else None}
        result = ViewConsistency(report=report, source=hull)
        if used < float(self.min_used_fraction) * n:
            err = StageError(self.name, f"only {used} of {n} views show an object ({describe_skips(sil)}); "
                                        f"a hull from so few is not to be trusted "
                                        f"(checks.min_used_fraction={float(self.min_used_fraction):g})")
            err.partial_result = result
            raise err
        if self.hull_inside_cameras and inside is False:
            err = StageError(self.name, f"the hull lies outside the ring of cameras (its centroid is "
                                        f"{report['hull_centroid_from_cameras_mm']:.0f} mm from their centre): the "
                                        "silhouettes are not of one object in front of the cameras; check what the "
                                        "segmentation finds (the recording's segment/mask), or try segment=background "
                                        "or segment=color")
            err.partial_result = result
            raise err
        return result
