"""``segment=color``: an object colour model, a Gaussian in Lab, for an object of any colour.

**The model** (``cv2.cvtColor`` to Lab, float, L in 0..100).

* With ``color_bgr`` given: a Lambertian object's pixels are its colour times a shading factor
  (the simulator's faces go from 0.35 to about 1.05 of ``color_bgr``), and darkening an object
  moves it a long way in Lab (L and chroma both fall).  So the Gaussian is centred on the Lab
  colour of the middle shade and elongated along the shading line: covariance
  ``spread_lab²·I + (|t|/4)²·t̂t̂ᵀ`` (the ends of the range at 2 σ), t the Lab segment from ``shade_range[0]·color_bgr`` to
  ``shade_range[1]·color_bgr``; ``spread_lab`` is the default spread across it.
* With ``color_bgr: null``: learned once, from the first view the stage sees: the largest
  8-connected blob of saturated pixels (Lab chroma √(a² + b²) above ``learn_chroma``) after an
  opening, eroded by one pixel (no mixed edge pixels), gives the mean and covariance of its Lab
  colours (plus ``spread_lab²·I``, so a uniformly lit face does not make the model a needle).
  The paper's rooms are muted (walls, a grey table): the object is the colourful thing in view.
  The learned model is kept for the later views of the run.

**The mask**: Mahalanobis distance to the model at most ``max_mahalanobis`` (the object's core),
then the object's side of the score's 50 % level next to that core (``edge_px``), then the
redness stage's opening, closing and small-blob removal (keeping, on the scan band, a thin silhouette
the opening removed: see ``clean_mask``).

**The score** (8-bit levels): the projection of each pixel's BGR colour onto the direction from the
background's typical colour to the object's, ``s = (I - b)·(o - b)/|o - b|``, with b the median
BGR of a ring of pixels around the core (``ring_px`` wide: the background the object's edges are
seen against) and o the median BGR of the core.  It is an affine function of the pixel's BGR
values, so a mixed pixel (1-c)·B + c·O scores (1-c)·s(B) + c·s(O): linear in coverage, which
neither a Mahalanobis distance nor anything computed in Lab (a non-linear transform of BGR) is.
Like redness R - (G+B)/2 it is a fixed BGR direction per view, chosen for the object's colour
instead of red, and 0 on the typical background.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional

import cv2
import numpy as np

from softgrasp.errors import ConfigError, StageError
from softgrasp.stages.base import View, ViewStage, register
from softgrasp.stages.segment.base import Segmentation
from softgrasp.stages.segment.redness import _disk, check_cleaning, clean_mask, scan_band

__all__ = ["ColorSegment", "lab", "model_from_color", "model_from_image"]

#: what the scan found when no object crosses its circle, and what to try (the one-line error)
NO_COLOR = "nothing of the object's colour"
NO_COLOR_HINT = ("is segment.color_bgr the object's colour (null: learned from the first view)? "
                 "try segment=background with a background pass")


def lab(bgr: np.ndarray) -> np.ndarray:
    """Lab (float32; L 0..100, a, b about -128..127) of BGR uint8 or float 0..255 colours (..., 3)."""
    a = np.asarray(bgr, np.float32).reshape(-1, 1, 3) / 255.0
    return cv2.cvtColor(a, cv2.COLOR_BGR2LAB).reshape(np.shape(bgr))


def model_from_color(color_bgr, spread_lab: float, shade_range=(0.35, 1.05)) -> tuple[np.ndarray, np.ndarray]:
    """(mean (3,), covariance (3, 3)) in Lab of a shaded object of colour ``color_bgr``."""
    c = np.asarray(color_bgr, float)
    lo, hi = (lab(np.clip(c * s, 0, 255)).astype(float) for s in shade_range)
    mid = lab(np.clip(c * 0.5 * (shade_range[0] + shade_range[1]), 0, 255)).astype(float)
    t = hi - lo
    cov = spread_lab ** 2 * np.eye(3) + np.outer(t, t) / 16.0  # the shading range's ends at 2 σ
    return mid, cov


def model_from_image(image: np.ndarray, chroma_min: float, spread_lab: float,
                     open_px: int = 2) -> tuple[np.ndarray, np.ndarray] | None:
    """(mean, covariance) in Lab of the largest blob of saturated colour, or None if there is none."""
    L = lab(image)
    sat = (np.hypot(L[..., 1], L[..., 2]) > chroma_min).astype(np.uint8)
    if open_px > 0:
        sat = cv2.morphologyEx(sat, cv2.MORPH_OPEN, _disk(open_px))
    n, lab_img, stats, _ = cv2.connectedComponentsWithStats(sat, connectivity=8)
    if n <= 1:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    blob = cv2.erode((lab_img == k).astype(np.uint8), _disk(1))
    pix = L[blob > 0].astype(float)
    if len(pix) < 20:
        return None
    return pix.mean(axis=0), np.cov(pix.T) + spread_lab ** 2 * np.eye(3)


@register("segment", "color")
@dataclass
class ColorSegment(ViewStage):
    """An object colour model (a Gaussian in Lab, given by ``color_bgr`` or learned from the first
    view); the score is the BGR projection onto background → object colour, linear in coverage.
    See the module's doc."""

    name = "segment"
    per_pixel_background = False  # no per-pixel background: the scan reads six rows across an edge (band.band_crop's reach)
    color_bgr: Optional[List[int]] = None  # the object's colour (BGR, 0..255); null: learn it from the first view
    spread_lab: float = 8.0  # Lab spread across the shading line (and added to a learned covariance)
    shade_range: List[float] = field(default_factory=lambda: [0.35, 1.05])  # shading of the object's faces
    max_mahalanobis: float = 3.0  # the object's core: Mahalanobis distance to the model at most this
    learn_chroma: float = 30.0  # learning: pixels with Lab chroma above this are candidates
    ring_px: int = 6  # the background's colour: median of a ring this wide around the core
    edge_px: int = 2  # mixed pixels within this distance of the core, above the 50 % score level, are object
    open_px: int = 1
    close_px: int = 1
    min_area_px: int = 30

    def __post_init__(self) -> None:
        if self.color_bgr is not None:
            c = list(self.color_bgr)
            if len(c) != 3 or not all(isinstance(v, (int, float)) and 0 <= v <= 255 for v in c):
                raise ConfigError("color_bgr", f"need 3 numbers in [0, 255] (B, G, R) or null, got {self.color_bgr}")
        check_cleaning(self)
        for key in ("edge_px",):
            if int(getattr(self, key)) < 0:
                raise ConfigError(key, f"must be >= 0, got {getattr(self, key)}")
        if int(self.ring_px) < 1:
            raise ConfigError("ring_px", f"must be >= 1, got {self.ring_px}")
        for key in ("spread_lab", "max_mahalanobis", "learn_chroma"):
            v = float(getattr(self, key))
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(key, f"must be finite and > 0, got {getattr(self, key)}")
        sr = list(self.shade_range)
        if len(sr) != 2 or not 0 < float(sr[0]) < float(sr[1]):
            raise ConfigError("shade_range", f"need [lo, hi] with 0 < lo < hi, got {self.shade_range}")
        self._model: tuple[np.ndarray, np.ndarray] | None = None
        if self.color_bgr is not None:
            self._model = model_from_color(self.color_bgr, float(self.spread_lab), tuple(map(float, sr)))

    def __call__(self, view: View) -> Segmentation:
        img = view.image
        if img.ndim != 3 or img.shape[2] != 3 or img.size == 0:
            raise ValueError(f"segment: need an (H, W, 3) colour image, got shape {img.shape}")
        if self._model is None:
            self._model = model_from_image(img, float(self.learn_chroma), float(self.spread_lab))
            if self._model is None:
                raise StageError("segment", f"no saturated blob (Lab chroma > {float(self.learn_chroma):g}) to learn "
                                            "the object's colour from: give segment.color_bgr", view.index)
        return self.segment(img, scan_band(view.camera, img.shape))

    def segment(self, img: np.ndarray, band: np.ndarray | None = None) -> Segmentation:
        """The segmentation of ``img``; ``band``: the pixels the scan reads (clean_mask keeps a thin
        silhouette there)."""
        mean, cov = self._model
        h, w = img.shape[:2]
        # the Mahalanobis distance is only needed where the colour can be near the model: a box
        # test on the Lab values first would cost as much as the distance, so it is computed whole
        # Lab of the uint8 image (OpenCV's 8-bit Lab: L·255/100, a + 128, b + 128: 1-level steps, ample for a
        # gate), whitened by the model in one affine transform: d² = |W·(x - mean)|²
        P = np.linalg.inv(cov)
        W = np.linalg.cholesky(P).T  # P = WᵀW
        S = np.diag([100.0 / 255.0, 1.0, 1.0])
        A = np.zeros((3, 4), np.float32)
        A[:, :3] = W @ S
        A[:, 3] = W @ (np.array([0.0, -128.0, -128.0]) - mean)
        z = cv2.transform(cv2.cvtColor(img, cv2.COLOR_BGR2LAB).astype(np.float32), A)
        d2 = cv2.transform(cv2.multiply(z, z), np.ones((1, 3), np.float32)).reshape(h, w)
        valid = cv2.transform(img, np.ones((1, 3), np.float32)) > 0  # outside the mirror the image is black
        core = ((d2 <= float(self.max_mahalanobis) ** 2) & valid.reshape(h, w)).view(np.uint8)
        if cv2.countNonZero(core) == 0:
            return _result(core, np.zeros((h, w), np.float32))
        core = clean_mask(core.copy(), 1, 0, 0)  # the core's colour levels without salt
        ring = cv2.dilate(core, _disk(int(self.ring_px))) & ~core & 1
        valid = valid.reshape(h, w)
        o = np.median(img[core > 0].astype(np.float32), axis=0) if core.any() else np.asarray(
            self.color_bgr or img.reshape(-1, 3).mean(axis=0), np.float32)
        rb = img[(ring > 0) & valid]
        b = np.median(rb.astype(np.float32), axis=0) if len(rb) else np.median(img[valid].astype(np.float32), axis=0)
        u = o - b
        con = float(np.linalg.norm(u))
        if con < 1e-6:
            return _result(np.zeros((h, w), np.uint8), np.zeros((h, w), np.float32))
        u = (u / con).astype(np.float32)
        score = cv2.transform(img.astype(np.float32), np.append(u, -np.float32(b @ u))[None, :].astype(np.float32))
        score = score.reshape(h, w)
        mask = core
        if int(self.edge_px) > 0:
            near = cv2.dilate(core, _disk(int(self.edge_px)))
            mask = (near.astype(bool) & (score >= 0.5 * con)).view(np.uint8) | core
        mask = np.ascontiguousarray(mask)
        clean_mask(mask, int(self.open_px), int(self.close_px), int(self.min_area_px), band=band)
        return _result(mask, score.astype(np.float32))


def _result(mask: np.ndarray, score: np.ndarray) -> Segmentation:
    return Segmentation(mask=mask, score=score, no_object=NO_COLOR, no_object_hint=NO_COLOR_HINT)
