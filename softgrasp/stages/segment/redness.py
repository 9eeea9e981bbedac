"""``segment=redness``: the paper's red object from the background.

Two outputs: a binary mask after the paper's noise elimination (threshold,
morphological opening and closing, small-blob removal), which says *where* the
object is; and a continuous redness score R - (G+B)/2, which is linear in the
fraction of a pixel the object covers and so keeps the sub-pixel edge
information the scan needs (docs/accuracy.md).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np
from omegaconf import DictConfig, OmegaConf

from softgrasp.errors import ConfigError
from softgrasp.stages.base import View, ViewStage, register
from softgrasp.stages.segment.base import Segmentation

__all__ = ["RednessSegment", "Segmentation", "clean_mask", "redness", "scan_band", "segment"]

_REDNESS = np.array([[-0.5, -0.5, 1.0]], np.float32)  # BGR weights
#: what the scan found when no object crosses its circle, and what to try (the one-line error)
NO_RED = "nothing red"
NO_RED_HINT = ("is the object what the segmentation looks for (segment=redness finds a red object)? "
               "try segment=background with a background pass, or segment=color")
_BAND_ROWS = 64
#: images up to this many pixels (a band's crop, ~231 x 231 on the paper's camera) are converted in one pass
_ONE_PASS_PX = 256 * 256


def redness(image_bgr: np.ndarray) -> np.ndarray:
    """R - (G+B)/2 per pixel (float32, 8-bit levels): linear in the object's coverage."""
    if image_bgr.dtype != np.uint8 or image_bgr.ndim != 3 or image_bgr.shape[2] != 3:
        img = image_bgr.astype(np.float32)
        return img[..., 2] - 0.5 * (img[..., 0] + img[..., 1])
    # one weighted sum per pixel (cv2.transform) instead of three strided passes, converted to
    # float32 a band of rows at a time so the intermediate stays in cache.  Exact: every term
    # is a multiple of 1/2 below 2**9, whatever the order of the sum
    h, w = image_bgr.shape[:2]
    if h * w <= _ONE_PASS_PX:  # a band's crop: one conversion and one transform cost less than the bands'
        return cv2.transform(image_bgr.astype(np.float32), _REDNESS)
    out = np.empty((h, w), np.float32)
    buf = np.empty((min(h, _BAND_ROWS), w, 3), np.float32)
    for r0 in range(0, h, _BAND_ROWS):
        r1 = min(r0 + _BAND_ROWS, h)
        np.copyto(buf[:r1 - r0], image_bgr[r0:r1], casting="unsafe")
        cv2.transform(buf[:r1 - r0], _REDNESS, dst=out[r0:r1])
    return out


@functools.lru_cache(maxsize=32)
def _disk(r: int) -> np.ndarray:
    # a 3x3 "ellipse" is a cross, which would eat the corners of every blob
    shape = cv2.MORPH_RECT if r <= 1 else cv2.MORPH_ELLIPSE
    k = cv2.getStructuringElement(shape, (2 * r + 1, 2 * r + 1))
    k.flags.writeable = False  # one kernel per radius, shared by every call
    return k


def _drop_small_blobs(mask: np.ndarray, min_area: int) -> None:
    """Zero, in place, every 8-connected component of ``mask`` with fewer than ``min_area`` pixels.

    Labelling the whole image (``cv2.connectedComponentsWithStats``) costs more than the rest
    of the stage; the blobs' outer borders (``cv2.findContours``, one per 8-connected
    component) are an order of magnitude cheaper and settle almost every blob: one whose
    border is 8·min_area points long is not small (the trace, a function of the last two
    pixels, passes a pixel at most 8 times, once from each neighbour).  The pixels of any
    other are counted in its bounding box, which holds the whole component: directly when
    no other component's box meets it, else by labelling the box.
    """
    contours, hier = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if hier is None:
        return
    # the others are the borders of holes (a crop's few contours: a Python pass costs less than numpy's)
    outer = ([i for i, h in enumerate(hier[0].tolist()) if h[3] < 0] if len(hier[0]) <= 64
             else np.flatnonzero(hier[0][:, 3] < 0).tolist())
    unsure = [i for i in outer if len(contours[i]) < 8 * min_area]
    if not unsure:
        return
    boxes = {i: cv2.boundingRect(contours[i]) for i in outer} if len(outer) <= 64 else None
    for i in unsure:
        c = contours[i]
        x, y, w, h = boxes[i] if boxes is not None else cv2.boundingRect(c)
        box = mask[y:y + h, x:x + w]
        if boxes is not None and sum(bx < x + w and x < bx + bw and by < y + h and y < by + bh
                                     for bx, by, bw, bh in boxes.values()) == 1:
            # no other component reaches into the box (its own is the one box that meets it)
            if cv2.countNonZero(box) < min_area:
                box[:] = 0
            continue
        _, lab, stats, _ = cv2.connectedComponentsWithStats(box, connectivity=8)
        k = lab[c[0, 0, 1] - y, c[0, 0, 0] - x]  # the component this border belongs to
        if stats[k, cv2.CC_STAT_AREA] < min_area:
            box[lab == k] = 0


#: the largest opening / closing radius (px): the disk kernel costs (2r+1)² operations a pixel of
#: the object's box (r = 64: 16 641) and an opening wider than the paper camera's ~70 px scan
#: circle erases the silhouette it crosses (r = 100 000 asked for 40 GB)
MORPH_MAX_PX = 64


def check_cleaning(cfg) -> None:
    """The mask-cleaning keys of a segment stage: 0 <= open_px, close_px <= MORPH_MAX_PX, min_area_px >= 0."""
    for key in ("open_px", "close_px", "min_area_px"):
        if not hasattr(cfg, key):
            continue
        v = int(getattr(cfg, key))
        hi = MORPH_MAX_PX if key != "min_area_px" else None
        if v < 0 or (hi is not None and v > hi):
            rng = f"[0, {hi}] px (a disk of radius r costs (2r+1)² operations a pixel)" if hi else ">= 0"
            raise ConfigError(key, f"must lie in {rng}, got {getattr(cfg, key)}" if hi else
                              f"must be >= 0, got {getattr(cfg, key)}")


#: samples of the scan curve that :func:`scan_band` marks: the scan's default (scan.samples), on the same
#: θ grid, so the band holds exactly the pixels its mask is read at
_BAND_SAMPLES = 4096
_BANDS: dict = {}


def scan_band(cam, shape: tuple[int, int]) -> np.ndarray | None:
    """uint8 (H, W) in {0, 1}: the pixels the scan reads the mask at on ``cam``'s images (the nearest
    pixel, rounded half to even as cv2.remap does, of each of 4096 points of the grasp plane's image
    curve), or None without a camera.  Cached per camera and image size."""
    if cam is None or not hasattr(cam, "scan_curve") or not hasattr(cam, "key"):
        return None
    key = (cam.key(), tuple(shape[:2]))
    if key not in _BANDS:
        h, w = shape[:2]
        with np.errstate(all="ignore"):
            pts = np.asarray(cam.scan_curve(np.arange(_BAND_SAMPLES) * (2 * np.pi / _BAND_SAMPLES)), float)
        pts = pts[np.isfinite(pts).all(axis=1) & (np.abs(pts) < 2**30).all(axis=1)]
        band = np.zeros((h, w), np.uint8)
        x, y = np.rint(pts[:, 0]).astype(np.int64), np.rint(pts[:, 1]).astype(np.int64)
        ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
        band[y[ok], x[ok]] = 1
        _BANDS[key] = band
        if len(_BANDS) > 16:
            _BANDS.pop(next(iter(_BANDS)))
    return _BANDS[key]


def _restore_thin(raw: np.ndarray, opened: np.ndarray, band: np.ndarray, open_px: int, min_area_px: int) -> np.ndarray:
    """``opened`` with what the opening erased from the scan curve put back, where it is no salt.

    The opening removes whatever is narrower than its disk: salt, a spur of noise on an edge, but
    also a silhouette only 2-3 px wide where the curve crosses it (a 6 mm sliver seen end-on, an
    8 mm cube at 200 mm), which the continuous score still places to a fraction of a pixel.  Each
    crossing of the curve by the unopened mask (an 8-connected piece of ``raw`` on ``band``) of which
    the opening kept no pixel would leave the scan no arc: the pieces the opening removed there
    (8-connected pieces of ``raw`` and not ``opened`` meeting the crossing) are put back when the
    unopened blob they belong to holds at least max(min_area_px, (2·open_px + 1)²) pixels, more than
    a blob the small-blob step removes and than the opening's own disk: not a speck but an object
    seen narrowly.  A crossing the opening only shortened keeps its arc and is left as the paper's
    cleaning made it, so where no crossing was erased ``opened`` is returned unchanged."""
    on = cv2.bitwise_and(raw, band)
    if not cv2.countNonZero(on):
        return opened
    # every crossing pixel kept by the opening: no crossing can be erased (the usual case, two cheap calls
    # instead of labelling the crossings)
    if not cv2.countNonZero(cv2.subtract(on, opened)):
        return opened
    nc, cross = cv2.connectedComponents(on, connectivity=8)
    kept = np.zeros(nc, bool)
    kept[cross[(opened > 0) & (on > 0)]] = True  # the crossings the opening kept a pixel of
    erased = np.flatnonzero(~kept[1:]) + 1  # the others, ascending (np.setdiff1d's, at a tenth of its cost)
    if not len(erased):
        return opened
    need = max(int(min_area_px), (2 * int(open_px) + 1) ** 2)
    _, blob, stats, _ = cv2.connectedComponentsWithStats(raw, connectivity=8)
    _, piece = cv2.connectedComponents(cv2.subtract(raw, opened), connectivity=8)
    at = np.isin(cross, erased)
    big = stats[blob[at], cv2.CC_STAT_AREA] >= need
    put = np.unique(piece[at][big])
    put = put[put > 0]
    if not len(put):
        return opened
    out = opened.copy()
    out[np.isin(piece, put)] = 1
    return out


def clean_mask(mask: np.ndarray, open_px: int, close_px: int, min_area_px: int, fill_holes_px: int = 0,
               band: np.ndarray | None = None) -> np.ndarray:
    """Opening, closing, small-blob removal and, optionally, filling holes up to ``fill_holes_px`` pixels,
    in place.  Every segmentation cleans its mask this way.

    ``band`` (H, W uint8, :func:`scan_band`): the pixels the scan reads.  A piece the opening removed
    there is put back before the closing when it is a thin silhouette rather than salt (see
    :func:`_restore_thin`); without ``band`` (or where no such piece was removed) the paper's
    cleaning is unchanged.

    The steps only ever act near object pixels: they run on the mask's bounding box and a margin in
    which they read zeros whole-image or cropped alike (the closing grows the mask by close_px, and
    its erosion reads close_px further)."""
    x, y, w, h = cv2.boundingRect(mask)
    if w == 0 or not (open_px > 0 or close_px > 0 or min_area_px > 0 or fill_holes_px > 0):
        return mask
    margin = open_px + 2 * close_px + 2
    y0, y1 = max(y - margin, 0), min(y + h + margin, mask.shape[0])
    x0, x1 = max(x - margin, 0), min(x + w + margin, mask.shape[1])
    sub = mask[y0:y1, x0:x1]
    if open_px > 0:
        raw = sub
        sub = cv2.morphologyEx(sub, cv2.MORPH_OPEN, _disk(open_px))
        if band is not None and band.shape == mask.shape:
            sub = _restore_thin(raw, sub, band[y0:y1, x0:x1], open_px, min_area_px)
    if close_px > 0:
        sub = cv2.morphologyEx(sub, cv2.MORPH_CLOSE, _disk(close_px))
    sub = np.ascontiguousarray(sub)
    if min_area_px > 0:
        _drop_small_blobs(sub, min_area_px)
    if fill_holes_px > 0:
        contours, hier = cv2.findContours(sub, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
        if hier is not None:
            holes = [c for c, hh in zip(contours, hier[0]) if hh[3] >= 0 and cv2.contourArea(c) <= fill_holes_px]
            if holes:
                cv2.drawContours(sub, holes, -1, 1, thickness=cv2.FILLED)
    mask[y0:y1, x0:x1] = sub
    return mask


def _read(cfg, keys: tuple[str, ...]) -> list:
    """The config's values at ``keys``: an OmegaConf node converted once (each attribute read
    costs ~10-20 µs, as much as a morphology pass), a plain object read by attribute."""
    if isinstance(cfg, DictConfig):
        d = OmegaConf.to_container(cfg, resolve=True)
        return [d[k] for k in keys]
    return [getattr(cfg, k) for k in keys]


def segment(image_bgr: np.ndarray, cfg, band: np.ndarray | None = None) -> Segmentation:
    """Threshold, open, close, drop small blobs.  ``cfg`` is a RednessSegment (or anything with its fields);
    ``band``: the pixels the scan reads, where a thin silhouette the opening removed is kept (clean_mask).

    >>> img = np.zeros((20, 20, 3), np.uint8); img[5:15, 5:15] = (30, 30, 200)
    >>> int(segment(img, type("C", (), dict(red_threshold=40, open_px=1, close_px=1, min_area_px=5))).mask.sum())
    100
    """
    if image_bgr.ndim != 3 or image_bgr.shape[2] != 3 or image_bgr.size == 0:
        raise ValueError(f"segment: need an (H, W, 3) colour image, got shape {image_bgr.shape}")
    c = _read(cfg, ("red_threshold", "open_px", "close_px", "min_area_px"))
    threshold, open_px, close_px, min_area = float(c[0]), int(c[1]), int(c[2]), int(c[3])
    score = redness(image_bgr)
    mask = (score > threshold).view(np.uint8)  # a bool array's bytes are 0 and 1
    return Segmentation(mask=clean_mask(mask, open_px, close_px, min_area, band=band), score=score, no_object=NO_RED,
                        no_object_hint=NO_RED_HINT)


@register("segment", "redness")
@dataclass
class RednessSegment(ViewStage):
    """The paper's segmentation: redness R - (G+B)/2 (8-bit levels) above ``red_threshold`` is
    object, then opening (``open_px``, salt), closing (``close_px``, pepper) and removal of
    8-connected blobs under ``min_area_px`` pixels; on the scan band a thin silhouette the opening
    removed is kept (clean_mask).  The score stays the continuous redness."""

    name = "segment"
    per_pixel_background = False  # no per-pixel background: the scan reads six rows across an edge (band.band_crop's reach)
    # per-pixel redness, then morphology and blob counts: near the band, what the crop of
    # band.band_crop holds (its margin covers the disks and a blob's min_area_px) decides it
    band_ok = True
    red_threshold: float = 40.0  # R - (G+B)/2 above this (8-bit levels) is object
    open_px: int = 1  # morphological opening radius (salt removal)
    close_px: int = 1  # closing radius (pepper removal)
    min_area_px: int = 30  # connected components smaller than this are noise

    def __post_init__(self) -> None:
        check_cleaning(self)
        if not np.isfinite(float(self.red_threshold)):
            raise ConfigError("red_threshold", f"must be finite, got {self.red_threshold}")

    def __call__(self, view: View) -> Segmentation:
        return segment(view.image, self, scan_band(view.camera, view.image.shape))
