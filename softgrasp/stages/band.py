"""The band path (issue 17): the view stages read only the crop of the image around the scan band.

The scan reads the image along the grasp plane's curve (samples, and a few pixel rows across
each silhouette edge), and the paper's segmentation acts only near what it finds there.  So
when nothing needs the whole image (no recording of images and masks) and every view stage
says it can (``band_ok``: it reads nothing beyond its own reach), the capture hands each view
stage the crop holding the curve's bounding box plus that reach: a simulator renders only the
crop (softgrasp/hardware/sim/render.py, every pixel bit-identical to its whole-image render),
another rig's frame is cropped.  The crop's camera is the same model with the principal point
shifted by the crop's origin, so a pixel of the crop lifts to exactly the ray its full-image
pixel lifts to; after the view stages the view gets the whole camera back and the scan's pixel
positions are shifted back into the whole image.  The results are the whole-image path's: the
test (tests/test_band_path.py) runs both on the same scenes and compares hull and grasp to 1e-9.

What reads the whole image, so runs without the band path: the recording of images and masks,
``segment=background`` (its exposure match and change test are over the whole view),
``segment=color`` (its colour model from the whole view), a lab's view stage that does not
declare ``band_ok``, and ``capture.policy=nbv`` (not built: its views come one at a time).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softgrasp.camera.model import CameraModel
from softgrasp.stages.scan.circle import WIDE_ROWS

__all__ = ["BAND_MODES", "BandCrop", "band_crop", "crop_image", "whole_image_reason", "restore_view"]

#: what ``pipeline.band`` may be
BAND_MODES = ("auto", "whole")


@dataclass(frozen=True)
class BandCrop:
    """The pixel box [x0, x1) × [y0, y1) of the whole image and the crop's camera."""

    x0: int
    y0: int
    x1: int  # exclusive
    y1: int
    camera: CameraModel  # the crop's camera: same model, principal point shifted
    fraction: float  # share of the full image's pixels in the crop

    @property
    def box(self) -> tuple[int, int, int, int]:
        return self.x0, self.y0, self.x1, self.y1


def band_crop(cam: CameraModel, scan, segment, samples: int | None = None) -> BandCrop:
    """The crop holding every pixel ``scan`` can read on ``cam``'s images, and its camera.

    ``scan`` and ``segment`` are the run's scan and segment stages (``window_px``, ``level_px``;
    ``open_px``, ``close_px``: how far they reach); ``samples`` defaults to the scan's.
    """
    n = int(scan.samples) if samples is None else int(samples)
    pts = cam.scan_curve(np.arange(n) * (2 * np.pi / n))
    # _refine_2d reads ceil(window + level + 1) pixels either side of an edge, on rows up to 3
    # up/down, or WIDE_ROWS / 2 where the segmentation gives each pixel's background (a stage that
    # does not say, a lab's, is taken to), each shifted along by the edge's tilt (at most a pixel a
    # row); morphology reaches open_px + close_px further; +2 for rounding.
    rows = WIDE_ROWS // 2 if getattr(segment, "per_pixel_background", True) else 3
    reach = int(np.ceil(float(scan.window_px) + float(scan.level_px[1]) + 1)) + rows + 1
    margin = reach + int(segment.open_px) + int(segment.close_px) + 2
    # a blob the small-blob step (or the thin-silhouette restore) keeps or drops by its pixel count:
    # one that reaches the scan's pixels from beyond the crop has more than this many pixels inside
    # it (an 8-connected path moves a pixel a step), so the crop keeps what the whole image keeps
    # (the restore keeps a piece of max(min_area_px, (2·open_px + 1)²) pixels, whatever min_area_px is)
    blob = int(getattr(segment, "min_area_px", 0) or 0)
    opening = int(segment.open_px)
    margin += max(blob, (2 * opening + 1) ** 2) if opening > 0 else blob
    # an even origin: a pixel position on a half-integer rounds (half to even, as np.rint and OpenCV's
    # remap do) to the same pixel in the crop and in the whole image
    x0 = max(int(np.floor(pts[:, 0].min())) - margin, 0) // 2 * 2
    y0 = max(int(np.floor(pts[:, 1].min())) - margin, 0) // 2 * 2
    x1 = min(int(np.ceil(pts[:, 0].max())) + margin + 1, cam.width)
    y1 = min(int(np.ceil(pts[:, 1].max())) + margin + 1, cam.height)
    crop_cam = cam.with_changes(width=x1 - x0, height=y1 - y0, cx=cam.cx - x0, cy=cam.cy - y0)
    return BandCrop(x0, y0, x1, y1, crop_cam, (x1 - x0) * (y1 - y0) / (cam.width * cam.height))


def crop_image(image: np.ndarray, crop: BandCrop) -> np.ndarray:
    """The crop's pixels (a view, no copy)."""
    return image[crop.y0:crop.y1, crop.x0:crop.x1]


def whole_image_reason(cfg, view_stages: list, capture) -> str | None:
    """Why this run's view stages read the whole image, or None when the band path applies."""
    if str(cfg.pipeline.get("band", "auto")) == "whole":
        return "pipeline.band=whole"
    if bool(cfg.recording.enabled) and bool(cfg.recording.images):
        return "the recording logs every view's image and mask (recording.images)"
    if capture is None:
        return "no capture stage"
    if capture.policy != "uniform":
        return f"capture.policy={capture.policy}"
    for st in view_stages:
        if not getattr(st, "band_ok", False):
            return f"the view stage {getattr(st, 'name', type(st).__name__)} ({type(st).__name__}) reads the whole image"
    if band_stages(view_stages) is None:
        return "no scan stage with window_px and level_px, or no segment stage with open_px and close_px"
    return None


def band_stages(view_stages: list):
    """(the scan stage, the segment stage) whose reach sets the crop's margin, or None."""
    scan = next((s for s in view_stages if hasattr(s, "window_px") and hasattr(s, "level_px")), None)
    seg = next((s for s in view_stages if hasattr(s, "open_px") and hasattr(s, "close_px")), None)
    return None if scan is None or seg is None else (scan, seg)


def restore_view(view, camera: CameraModel) -> None:
    """After the view stages: the whole camera back on ``view``, the scan's pixels in the whole image.
    The segmentation (mask, score) stays the crop's; ``view.extras['crop']`` says where it lies."""
    x0, y0 = view.extras["crop"][:2]
    view.camera = camera
    sc = view.scan
    if sc is not None:
        sc.p_s = np.asarray(sc.p_s, float) + (x0, y0)
        sc.p_e = np.asarray(sc.p_e, float) + (x0, y0)
