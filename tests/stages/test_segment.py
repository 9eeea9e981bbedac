import cv2
import numpy as np
import pytest

from softgrasp.stages.segment import RednessSegment as SegmentConfig
from softgrasp.stages.segment.redness import _disk, redness, segment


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


def _reference_segment(img, cfg):
    """The stage as first written: float32 planes, whole-image labelling of the blobs."""
    f = img.astype(np.float32)
    score = f[..., 2] - 0.5 * (f[..., 0] + f[..., 1])
    mask = (score > cfg.red_threshold).astype(np.uint8)
    if cfg.open_px > 0:
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _disk(cfg.open_px))
    if cfg.close_px > 0:
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, _disk(cfg.close_px))
    if cfg.min_area_px > 0:
        _, lab, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        small = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] < cfg.min_area_px)
        mask[np.isin(lab, small[small > 0])] = 0
    return mask, score


@pytest.mark.parametrize("seed", range(4))
def test_segment_equals_whole_image_labelling(seed):
    # blobs of every size, touching the border, nested in holes, thin diagonal lines
    rng = np.random.default_rng(seed)
    for k in range(40):
        h, w = (int(v) for v in rng.integers(1, 90 if k % 4 != 1 else 200, 2))
        img = np.empty((h, w, 3), np.uint8)
        img[:] = (120, 130, 125)
        cover = rng.random((h, w)) < rng.uniform(0.05, 0.7)
        img[cover] = (30, 30, 200)
        if k % 4 == 0:
            img[:] = rng.integers(0, 256, (h, w, 3))
        if k % 4 == 1:  # a few blobs in a large empty image, some at its border
            img[:] = (120, 130, 125)
            h, w = img.shape[:2]
            for _ in range(int(rng.integers(1, 5))):
                y, x, s = int(rng.integers(0, h)), int(rng.integers(0, w)), int(rng.integers(1, 12))
                img[y:y + s, x:x + s] = (30, 30, 200)
        for o, c, a in ((0, 0, 1), (1, 1, 30), (0, 1, 5), (2, 0, 200), (1, 0, 0), (1, 2, 10), (0, 3, 0), (0, 0, 0)):
            cfg = SegmentConfig(open_px=o, close_px=c, min_area_px=a)
            mask, score = _reference_segment(img, cfg)
            seg = segment(img, cfg)
            assert seg.mask.dtype == np.uint8 and seg.score.dtype == np.float32
            np.testing.assert_array_equal(seg.mask, mask)
            np.testing.assert_array_equal(seg.score, score)


def test_ring_around_a_blob_and_a_long_thin_blob():
    img = np.full((40, 60, 3), (120, 130, 125), np.uint8)
    img[5:16, 5:16] = (30, 30, 200)
    img[6:15, 6:15] = (120, 130, 125)  # a 40-px ring (a hole inside) ...
    img[9:12, 9:12] = (30, 30, 200)  # ... round a 9-px blob
    for i in range(25):  # a 1-px diagonal line: 25 px in a large bounding box
        img[10 + i // 2, 30 + i] = (30, 30, 200)
    for a in (9, 10, 25, 26, 40, 41):
        cfg = SegmentConfig(open_px=0, close_px=0, min_area_px=a)
        np.testing.assert_array_equal(segment(img, cfg).mask, _reference_segment(img, cfg)[0])
