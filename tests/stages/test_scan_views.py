"""scan_views: the scan of many views at once gives each view's scan_view result, to the bit
(softgrasp/stages/scan/circle.py).  The views: red sectors of known angles (test_scan_circle's
area-integrated drawing), with noise, one with nothing on the curve and one with the sector
before a background pass; the reference is scan_view on each view alone."""

from __future__ import annotations

import numpy as np
import pytest

from softgrasp.errors import StageError
from softgrasp.stages.scan import BinaryScan, CoverageScan, CrossingScan
from softgrasp.stages.scan.circle import scan_view, scan_views
from softgrasp.stages.segment import BackgroundSegment
from softgrasp.stages.segment.redness import segment
from softgrasp.stages.segment import RednessSegment

from .test_scan_circle import BG, CAM, sector_image


def _same(a, b) -> bool:
    if isinstance(a, StageError) or isinstance(b, StageError):
        return type(a) is type(b) and str(a) == str(b)
    return (a.theta_s == b.theta_s and a.theta_e == b.theta_e and a.method == b.method and a.arcs_deg == b.arcs_deg
            and a.chosen == b.chosen and a.contrast == b.contrast and np.array_equal(a.p_s, b.p_s)
            and np.array_equal(a.p_e, b.p_e))


def _views(seed: int = 0):
    rng = np.random.default_rng(seed)
    arcs = [(30.0, 47.3), (200.25, 215.0), (351.7, 8.4), (120.0, 121.2), (88.0, 140.0)]
    out = []
    for k, arc in enumerate(arcs):
        clean = sector_image([arc]).astype(float)
        img = np.clip(np.rint(clean + rng.normal(0, 3, clean.shape)), 0, 255).astype(np.uint8)
        seg = segment(img, RednessSegment())
        out.append((seg.mask, seg.score, k, img, seg.no_object, None))
    empty = np.clip(np.rint(np.broadcast_to(BG, (CAM.height, CAM.width, 3)) + rng.normal(0, 3, (CAM.height, CAM.width, 3))),
                    0, 255).astype(np.uint8)
    seg = segment(empty, RednessSegment())
    out.append((seg.mask, seg.score, len(arcs), empty, seg.no_object, None))  # nothing red on the curve
    img = sector_image([(60.0, 75.0)])
    bg = sector_image([])
    bseg = BackgroundSegment().segment(img, bg)
    out.append((bseg.mask, bseg.score, len(arcs) + 1, img, bseg.no_object, bseg.background))
    return out


@pytest.mark.parametrize("scan", [CoverageScan(), CrossingScan(), BinaryScan(), CoverageScan(row_window_px=1.0)])
def test_many_views_at_once_are_each_views_scan(scan):
    inputs = _views()
    ref = []
    for mask, score, view, img, no_object, bg in inputs:
        try:
            ref.append(scan_view(mask, score, CAM, scan, view=view, image_bgr=img, no_object=no_object,
                                 background_bgr=bg))
        except StageError as e:
            ref.append(e)
    got = scan_views(inputs, CAM, scan)
    assert isinstance(got[5], StageError) and "no object on the scan circle" in str(got[5])
    assert all(_same(a, b) for a, b in zip(ref, got))
    # the sectors' true angles: the batch measures them as each view alone does
    assert np.rad2deg(got[0].theta_s) == pytest.approx(30.0, abs=0.1 if scan.method == "binary" else 0.05)


def test_views_without_their_images_scan_on_the_score():
    """No image: the ends are placed on the score alone (float32 steps, one at a time)."""
    inputs = [(m, s, v, None, n, None) for m, s, v, _, n, _ in _views()[:3]]
    ref = [scan_view(m, s, CAM, CoverageScan(), view=v) for m, s, v, _, _, _ in inputs]
    assert all(_same(a, b) for a, b in zip(ref, scan_views(inputs, CAM, CoverageScan())))


def test_a_stage_that_scans_its_own_way_is_called_view_by_view():
    """A subclass with its own __call__ is not batched by the class it came from (band path)."""
    class MyScan(CoverageScan):
        def __call__(self, view):
            return super().__call__(view)

    class MyBatched(CoverageScan):
        pass

    assert CoverageScan().batch is not None and MyBatched().batch is not None
    assert MyScan().batch is None
