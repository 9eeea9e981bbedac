import numpy as np
import pytest

from softgrasp.config import SegmentConfig
from softgrasp.stages.segment import redness, segment


def _img():
    img = np.full((60, 80, 3), (120, 130, 125), np.uint8)
    img[20:40, 30:50] = (30, 30, 200)
    return img


def test_red_square_is_found_exactly():
    seg = segment(_img(), SegmentConfig())
    assert seg.mask[20:40, 30:50].all() and seg.mask.sum() == 400


def test_salt_and_small_blobs_are_removed():
    img = _img()
    img[5, 5] = (0, 0, 255)  # a red salt pixel
    img[50:53, 60:63] = (0, 0, 255)  # a small red blob (9 px < min_area 30)
    seg = segment(img, SegmentConfig())
    assert seg.mask[5, 5] == 0 and seg.mask[50:53, 60:63].sum() == 0 and seg.mask.sum() == 400


def test_redness_is_linear_in_coverage():
    obj, bg = np.array([30.0, 30.0, 200.0]), np.array([120.0, 130.0, 125.0])
    mix = np.stack([c * obj + (1 - c) * bg for c in (0.0, 0.25, 0.5, 1.0)])[None].astype(np.float32)
    s = redness(mix)[0]
    np.testing.assert_allclose((s - s[0]) / (s[-1] - s[0]), [0, 0.25, 0.5, 1.0], atol=1e-6)


def test_empty_image_is_refused():
    with pytest.raises(ValueError, match="colour image"):
        segment(np.zeros((0, 0, 3), np.uint8), SegmentConfig())
