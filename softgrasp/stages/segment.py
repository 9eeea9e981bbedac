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

__all__ = ["Segmentation", "redness", "segment"]


@dataclass
class Segmentation:
    mask: np.ndarray  # (H, W) uint8 {0, 1}: object after noise elimination
    score: np.ndarray  # (H, W) float32: redness R - (G+B)/2 in 8-bit levels


def redness(image_bgr: np.ndarray) -> np.ndarray:
    """R - (G+B)/2 per pixel (float32, 8-bit levels): linear in the object's coverage."""
    img = image_bgr.astype(np.float32)
    return img[..., 2] - 0.5 * (img[..., 0] + img[..., 1])


def _disk(r: int) -> np.ndarray:
    # a 3x3 "ellipse" is a cross, which would eat the corners of every blob
    shape = cv2.MORPH_RECT if r <= 1 else cv2.MORPH_ELLIPSE
    return cv2.getStructuringElement(shape, (2 * r + 1, 2 * r + 1))


def segment(image_bgr: np.ndarray, cfg) -> Segmentation:
    """Threshold, open, close, drop small blobs.  ``cfg`` is a SegmentConfig.

    >>> img = np.zeros((20, 20, 3), np.uint8); img[5:15, 5:15] = (30, 30, 200)
    >>> int(segment(img, type("C", (), dict(red_threshold=40, open_px=1, close_px=1, min_area_px=5))).mask.sum())
    100
    """
    if image_bgr.ndim != 3 or image_bgr.shape[2] != 3 or image_bgr.size == 0:
        raise ValueError(f"segment: need an (H, W, 3) colour image, got shape {image_bgr.shape}")
    score = redness(image_bgr)
    mask = (score > float(cfg.red_threshold)).astype(np.uint8)
    if cfg.open_px > 0:
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _disk(int(cfg.open_px)))
    if cfg.close_px > 0:
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, _disk(int(cfg.close_px)))
    if cfg.min_area_px > 0:
        n, lab, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        small = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] < int(cfg.min_area_px))
        small = small[small > 0]
        if len(small):
            mask[np.isin(lab, small)] = 0
    return Segmentation(mask=mask, score=score)
