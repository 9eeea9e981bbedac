"""What every segmentation stage returns."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Segmentation", "NO_OBJECT", "NO_OBJECT_HINT"]

#: what a segmentation that does not say otherwise found where the scan saw no object
NO_OBJECT = "nothing in the segmentation's mask"
#: and what to try then
NO_OBJECT_HINT = ("check what the segmentation finds (the recording's segment/mask), or try segment=background "
                  "with a background pass")


@dataclass
class Segmentation:
    """A view's segmentation, in image pixels.

    mask: (H, W) uint8 in {0, 1}, the object after noise elimination: says *where* it is;
    score: (H, W) float32, a continuous object score linear in the fraction of a pixel the
    object covers (for redness: R - (G+B)/2 in 8-bit levels): the sub-pixel scan reads it.

    Optional, for the one-line error when no view shows an object: ``no_object``, what the
    scan says it found instead ("nothing red"), and ``no_object_hint``, what to try.

    ``background``: (H, W, 3) float32 BGR, the colour each pixel would have without the object
    (segment=background's exposure-matched empty scene), or None.  With it the scan unmixes each
    pixel against its own background colour instead of one read beside the edge (a striped wall).
    """

    mask: np.ndarray
    score: np.ndarray
    no_object: str = NO_OBJECT
    no_object_hint: str = NO_OBJECT_HINT
    background: np.ndarray | None = None
