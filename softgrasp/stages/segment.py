"""Segment: the red object from the background.

Two outputs: a binary mask after the paper's noise elimination (threshold,
morphological opening and closing, small-blob removal), which says *where* the
object is; and a continuous redness score R - (G+B)/2, which is linear in the
fraction of a pixel the object covers and so keeps the sub-pixel edge
information the scan needs (DESIGN.md §6).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from omegaconf import DictConfig, OmegaConf

__all__ = ["Segmentation", "redness", "segment"]

_REDNESS = np.array([[-0.5, -0.5, 1.0]], np.float32)  # BGR weights
_BAND_ROWS = 64


@dataclass
class Segmentation:
    mask: np.ndarray  # (H, W) uint8 {0, 1}: object after noise elimination
    score: np.ndarray  # (H, W) float32: redness R - (G+B)/2 in 8-bit levels


def redness(image_bgr: np.ndarray) -> np.ndarray:
    """R - (G+B)/2 per pixel (float32, 8-bit levels): linear in the object's coverage."""
    if image_bgr.dtype != np.uint8 or image_bgr.ndim != 3 or image_bgr.shape[2] != 3:
        img = image_bgr.astype(np.float32)
        return img[..., 2] - 0.5 * (img[..., 0] + img[..., 1])
    # one weighted sum per pixel (cv2.transform) instead of three strided passes, converted to
    # float32 a band of rows at a time so the intermediate stays in cache.  Exact: every term
    # is a multiple of 1/2 below 2**9, whatever the order of the sum
    h, w = image_bgr.shape[:2]
    out = np.empty((h, w), np.float32)
    buf = np.empty((min(h, _BAND_ROWS), w, 3), np.float32)
    for r0 in range(0, h, _BAND_ROWS):
        r1 = min(r0 + _BAND_ROWS, h)
        np.copyto(buf[:r1 - r0], image_bgr[r0:r1], casting="unsafe")
        cv2.transform(buf[:r1 - r0], _REDNESS, dst=out[r0:r1])
    return out


def _disk(r: int) -> np.ndarray:
    # a 3x3 "ellipse" is a cross, which would eat the corners of every blob
    shape = cv2.MORPH_RECT if r <= 1 else cv2.MORPH_ELLIPSE
    return cv2.getStructuringElement(shape, (2 * r + 1, 2 * r + 1))


def _drop_small_blobs(mask: np.ndarray, min_area: int) -> None:
    """Zero, in place, every 8-connected component of ``mask`` with fewer than ``min_area`` pixels.

    Labelling the whole image (``cv2.connectedComponentsWithStats``) costs more than the rest
    of the stage; the blobs' outer borders (``cv2.findContours``, one per 8-connected
    component) are an order of magnitude cheaper and settle almost every blob: one whose
    border is 8·min_area points long is not small (the trace, a function of the last two
    pixels, passes a pixel at most 8 times, once from each neighbour).  The few others are
    labelled inside their bounding box only, which holds the whole component.
    """
    contours, hier = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if hier is None:
        return
    outer = hier[0][:, 3] < 0  # the others are the borders of holes
    for i in np.flatnonzero(outer).tolist():
        c = contours[i]
        if len(c) >= 8 * min_area:
            continue
        x, y, w, h = cv2.boundingRect(c)
        box = mask[y:y + h, x:x + w]
        _, lab, stats, _ = cv2.connectedComponentsWithStats(box, connectivity=8)
        k = lab[c[0, 0, 1] - y, c[0, 0, 0] - x]  # the component this border belongs to
        if stats[k, cv2.CC_STAT_AREA] < min_area:
            box[lab == k] = 0


def _read(cfg, keys: tuple[str, ...]) -> list:
    """The config's values at ``keys``: an OmegaConf node converted once (each attribute read
    costs ~10-20 µs, as much as a morphology pass), a plain object read by attribute."""
    if isinstance(cfg, DictConfig):
        d = OmegaConf.to_container(cfg, resolve=True)
        return [d[k] for k in keys]
    return [getattr(cfg, k) for k in keys]


def segment(image_bgr: np.ndarray, cfg) -> Segmentation:
    """Threshold, open, close, drop small blobs.  ``cfg`` is a SegmentConfig.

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
    if open_px > 0:
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _disk(open_px))
    if close_px > 0:
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, _disk(close_px))
    if min_area > 0:
        _drop_small_blobs(mask, min_area)
    return Segmentation(mask=mask, score=score)
