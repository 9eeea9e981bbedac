"""Scan stages: a segmented view in, ``ScanResult`` (θ_s, θ_e and their pixels) out (group ``scan``).

``scan=coverage`` (default), ``scan=crossing``, ``scan=binary``: one algorithm
(:mod:`softgrasp.stages.scan.circle`) with three ways of placing an edge; docs/method.md says
what each measures.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, List, Optional

import numpy as np

from softgrasp.errors import ConfigError, StageError
from softgrasp.stages.base import View, ViewStage, by_camera, register
from softgrasp.stages.scan.circle import ScanResult, scan_curve_samples, scan_view, scan_views
from softgrasp.stages.segment.base import NO_OBJECT

__all__ = ["ScanResult", "CircleScan", "CoverageScan", "CrossingScan", "BinaryScan"]


#: points on the scan curve: cv2.remap (which samples the curve) asserts fewer than SHRT_MAX
#: (32767) points a row; the paper camera's curve is ~440 px long, so 32 000 is ~70 a pixel
SAMPLES_MAX = 32_000


@dataclass
class CircleScan(ViewStage):
    """Walk the grasp plane's image curve (clockwise from image-up) and place where the object
    enters (θ_s) and leaves (θ_e) it.  Angles in radians, pixels (u, v) in the image."""

    name = "scan_circle"
    band_ok = True  # it reads the image along the curve and a few rows across each edge (band.band_crop's reach)
    method: ClassVar[str] = "coverage"
    samples: int = 4096  # points on the scan curve (0.09° apart)
    window_px: float = 1.6  # half-width over which coverage is integrated (the edge spreads ±1.5 px)
    level_px: List[float] = field(default_factory=lambda: [1.6, 3.0])  # where object/background colours are read
    merge_gap_deg: float = 1.0  # arcs closer than this are one (pepper noise inside the object)
    min_arc_deg: float = 0.5  # arcs narrower than this are noise
    # px: each row's crossing summed again over the pixels this close to its first estimate
    # (circle._window_share), for the rows unmixed against the colours read beside the edge
    # (segment=redness, color); None: the whole row.  background_row_window_px: the same for the
    # rows unmixed against each pixel's own background (segment=background) whose two colours are
    # closer in hue than background_row_window_contrast (levels: |B|·sin θ, circle.hue_contrast; a
    # white object before an off-white wall); None: every such row (JPEG's chroma spreads a strongly
    # coloured edge wider than the window)
    row_window_px: Optional[float] = 1.0
    background_row_window_px: Optional[float] = 1.0
    background_row_window_contrast: Optional[float] = 30.0
    # px [near, far]: where the rows without each pixel's background (segment=redness, color) read the
    # colours beside the edge (circle.MEDIAN_LEVEL_PX: nearer than level_px, fewer stripes between);
    # None: level_px
    median_level_px: Optional[List[float]] = field(default_factory=lambda: [1.0, 2.0])

    def __post_init__(self) -> None:
        if not 360 <= int(self.samples) <= SAMPLES_MAX:
            raise ConfigError("samples", f"must lie in [360, {SAMPLES_MAX}] points, got {self.samples} (the curve is "
                                         "sampled with cv2.remap, which takes fewer than 32767 points a row)")
        w = float(self.window_px)
        if not (np.isfinite(w) and 0 < w <= 20):
            raise ConfigError("window_px", f"must be in (0, 20] px, got {self.window_px}")
        lv = list(self.level_px)
        if len(lv) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v <= 30
                                   for v in lv):
            raise ConfigError("level_px", f"need [near, far], two numbers in [0, 30] px, got {lv!r}")
        if not lv[0] < lv[1]:
            raise ConfigError("level_px", f"need [near, far] with near < far, got {lv}")
        ml = self.median_level_px
        if ml is not None:
            ml = list(ml)
            if len(ml) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v <= 30
                                       for v in ml) or not ml[0] < ml[1]:
                raise ConfigError("median_level_px", f"need null (level_px) or [near, far], two numbers in [0, 30] px "
                                                     f"with near < far, got {self.median_level_px!r}")
        for key in ("row_window_px", "background_row_window_px"):
            rw = getattr(self, key)
            if rw is not None and not (isinstance(rw, (int, float)) and not isinstance(rw, bool) and 0.5 <= rw <= 6):
                raise ConfigError(key, f"must be null (the whole row) or in [0.5, 6] px, got {rw!r} (a straight "
                                       "edge straddles the pixels within 1 px of its crossing)")
        bc = self.background_row_window_contrast
        if bc is not None and not (isinstance(bc, (int, float)) and not isinstance(bc, bool) and 0 < bc <= 500):
            raise ConfigError("background_row_window_contrast", f"must be null (every row) or in (0, 500] levels of "
                                                                f"hue contrast, got {bc!r}")
        for key in ("merge_gap_deg", "min_arc_deg"):
            v = float(getattr(self, key))
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(key, f"must be >= 0, got {v:g}")

    def curve(self, camera) -> np.ndarray:
        """(samples, 2) pixels of the scan curve (cached per camera)."""
        return scan_curve_samples(camera, int(self.samples))[1]

    def __call__(self, view: View) -> ScanResult:
        seg = view.segmentation
        if seg is None:
            raise StageError(self.name, "no segmentation of this view to scan (is a segment stage before "
                                        "the scan in pipeline.stages?)", view.index)
        return scan_view(seg.mask, seg.score, view.camera, self, view=view.index, image_bgr=view.image,
                         no_object=getattr(seg, "no_object", NO_OBJECT),
                         background_bgr=getattr(seg, "background", None))

    def batch(self, views: list[View]) -> list[ScanResult | StageError]:
        """The scan of many views at once (:func:`~softgrasp.stages.scan.circle.scan_views`): each
        view's result as ``self(view)`` gives it, or the StageError it raises, in its place.  Views
        of one camera model (the band path's crop) are scanned together."""
        out, groups = by_camera(views, lambda v: None if v.segmentation is not None else StageError(
            self.name, "no segmentation of this view to scan (is a segment stage before the scan in "
                       "pipeline.stages?)", v.index))
        for ks in groups:
            inputs = [(views[k].segmentation.mask, views[k].segmentation.score, views[k].index, views[k].image,
                       getattr(views[k].segmentation, "no_object", NO_OBJECT),
                       getattr(views[k].segmentation, "background", None)) for k in ks]
            for k, r in zip(ks, scan_views(inputs, views[ks[0]].camera, self)):
                out[k] = r
        return out


@register("scan", "coverage")
@dataclass
class CoverageScan(CircleScan):
    """Edges placed by integrating each pixel's object coverage (colour unmixing) across ±window_px."""

    method: ClassVar[str] = "coverage"


@register("scan", "crossing")
@dataclass
class CrossingScan(CircleScan):
    """Edges at the linear 50 % crossing of the coverage."""

    method: ClassVar[str] = "crossing"


@register("scan", "binary")
@dataclass
class BinaryScan(CircleScan):
    """The paper's whole-pixel scan: the first and last sample inside the binary mask."""

    method: ClassVar[str] = "binary"
