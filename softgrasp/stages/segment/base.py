"""What every segmentation stage returns."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Segmentation"]


@dataclass
class Segmentation:
    """A view's segmentation, in image pixels.

    mask: (H, W) uint8 in {0, 1}, the object after noise elimination: says *where* it is;
    score: (H, W) float32, a continuous object score linear in the fraction of a pixel the
    object covers (for redness: R - (G+B)/2 in 8-bit levels): the sub-pixel scan reads it.
    """

    mask: np.ndarray
    score: np.ndarray
