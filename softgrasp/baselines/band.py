"""Band-only perception: segment and scan only the pixels the scan needs.

The scan reads the image along the grasp plane's curve (samples, and a few pixel
rows across each silhouette edge).  So the image is cropped to the curve's bounding
box plus a margin covering the scan's reach and the morphology's, and the *same*
stage functions (segment, scan_view, cone_from_pixels) run on the crop with a
camera model whose principal point is shifted by the crop's origin: a pixel of the
crop lifts to exactly the ray its full-image pixel lifts to.  (A connected component
cut by the crop's border is measured by its part inside the crop; the object's arc
on the curve is far larger than ``min_area_px``, and the benchmark checks that the
scan angles agree with the full-image path.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softgrasp.camera.model import CameraModel
from softgrasp.stages.cones import Cone, cone_from_pixels
from softgrasp.stages.scan.circle import ScanResult, scan_view
from softgrasp.stages.segment.redness import segment

__all__ = ["BandCrop", "band_crop", "crop_image", "perceive_band", "perceive_full"]


@dataclass(frozen=True)
class BandCrop:
    x0: int
    y0: int
    x1: int  # exclusive
    y1: int
    camera: CameraModel  # the crop's camera: same model, principal point shifted
    fraction: float  # share of the full image's pixels in the crop


def band_crop(cam: CameraModel, scan_cfg, seg_cfg, samples: int = 4096) -> BandCrop:
    """The crop holding every pixel the scan of ``cam`` can read, and its camera."""
    pts = cam.scan_curve(np.arange(samples) * (2 * np.pi / samples))
    # _refine_2d reads ceil(window + level + 1) pixels either side of an edge and 3 rows
    # up/down; morphology reaches open_px + close_px further; +2 for rounding.
    reach = int(np.ceil(float(scan_cfg.window_px) + float(scan_cfg.level_px[1]) + 1)) + 4
    margin = reach + int(seg_cfg.open_px) + int(seg_cfg.close_px) + 2
    x0 = max(int(np.floor(pts[:, 0].min())) - margin, 0)
    y0 = max(int(np.floor(pts[:, 1].min())) - margin, 0)
    x1 = min(int(np.ceil(pts[:, 0].max())) + margin + 1, cam.width)
    y1 = min(int(np.ceil(pts[:, 1].max())) + margin + 1, cam.height)
    crop_cam = cam.with_changes(width=x1 - x0, height=y1 - y0, cx=cam.cx - x0, cy=cam.cy - y0)
    return BandCrop(x0, y0, x1, y1, crop_cam, (x1 - x0) * (y1 - y0) / (cam.width * cam.height))


def crop_image(image: np.ndarray, crop: BandCrop) -> np.ndarray:
    """The crop's pixels (a view, no copy)."""
    return image[crop.y0:crop.y1, crop.x0:crop.x1]


def perceive_band(image: np.ndarray, crop: BandCrop, pose_xyz_yaw, perception_cfg,
                  view: int = 0) -> tuple[ScanResult, Cone]:
    """segment → scan → cone on the crop only."""
    sub = crop_image(image, crop)
    seg = segment(sub, perception_cfg.segment)
    sc = scan_view(seg.mask, seg.score, crop.camera, perception_cfg.scan, view=view, image_bgr=sub)
    return sc, cone_from_pixels(crop.camera, pose_xyz_yaw, sc.p_s, sc.p_e, view)


def perceive_full(image: np.ndarray, cam: CameraModel, pose_xyz_yaw, perception_cfg,
                  view: int = 0) -> tuple[ScanResult, Cone]:
    """segment → scan → cone on the whole image, as the pipeline (and the paper) does."""
    seg = segment(image, perception_cfg.segment)
    sc = scan_view(seg.mask, seg.score, cam, perception_cfg.scan, view=view, image_bgr=image)
    return sc, cone_from_pixels(cam, pose_xyz_yaw, sc.p_s, sc.p_e, view)
