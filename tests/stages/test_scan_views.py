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
            and a.chosen == b.chosen and np.array_equal(a.contrast, b.contrast, equal_nan=True)
            and np.array_equal(a.p_s, b.p_s)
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


def _one_by_one(inputs, scan) -> list:
    """scan_view of each input alone (its StageError in its place)."""
    ref = []
    for mask, score, view, img, no_object, bg in inputs:
        try:
            ref.append(scan_view(mask, score, CAM, scan, view=view, image_bgr=img, no_object=no_object,
                                 background_bgr=bg))
        except StageError as e:
            ref.append(e)
    return ref


@pytest.mark.parametrize("scan", [CoverageScan(), CrossingScan(), BinaryScan(), CoverageScan(row_window_px=None),
                                  CoverageScan(background_row_window_contrast=None, background_row_window_px=1.0)])
def test_many_views_at_once_are_each_views_scan(scan):
    inputs = _views()
    ref = _one_by_one(inputs, scan)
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
    """A subclass or a mixin with its own __call__ is not batched by the class it came from (the band
    path, stages.base.run_together), and an attribute that happens to be named batch is not called."""
    from dataclasses import dataclass

    from softgrasp.stages.base import batch_of

    class MyScan(CoverageScan):
        def __call__(self, view):
            return super().__call__(view)

    class Audited:
        def __call__(self, view):
            return super().__call__(view)

    class AuditedScan(Audited, CoverageScan):
        pass

    class MyBatched(CoverageScan):
        pass

    @dataclass
    class Sized(RednessSegment):
        batch: int = 4  # a config key of a lab's stage

    assert batch_of(CoverageScan()) is not None and batch_of(MyBatched()) is not None
    assert batch_of(MyScan()) is None and batch_of(AuditedScan()) is None and batch_of(Sized()) is None
    assert batch_of(RednessSegment()) is None  # no batch at all


def test_the_stages_run_together_as_view_by_view():
    """run_together over views some of which a stage refuses: each view ends as it would alone."""
    from softgrasp.stages.base import View, run_together, settle_view
    from softgrasp.stages.cones import SilhouetteCones
    from softgrasp.hardware.base import Pose

    def views():
        out = []
        for mask, score, k, img, _, _ in _views()[:6]:
            out.append(View(index=k, image=img, pose=Pose(0.0, -200.0, 69.0, 0.0), camera=CAM))
        return out

    stages = [RednessSegment(), CoverageScan(), SilhouetteCones()]
    together = views()
    run_together(stages, together)
    alone = views()
    for v in alone:
        try:
            for st in stages:
                v.attach(st(v))
            settle_view(v)
        except StageError as e:
            v.status, v.error = "skipped", str(e)
    assert [v.status for v in together] == [v.status for v in alone] and together[5].status == "skipped"
    assert [v.error for v in together] == [v.error for v in alone]
    for a, b in zip(together, alone):
        if a.status == "used":
            assert np.array_equal(a.cone.dir_s, b.cone.dir_s) and np.array_equal(a.cone.dir_e, b.cone.dir_e)


def test_a_nan_contrast_is_placed_as_one_view_alone_places_it():
    """A segmentation whose score is NaN on the background: the curve's contrast is NaN, which only
    a contrast below 10 counts as none, in the batch as in scan_view."""
    inputs = []
    for mask, score, k, img, no_object, bg in _views()[:5]:
        score = score.copy()
        score[mask == 0] = np.nan
        inputs.append((mask, score, k, img, no_object, bg))
    ref = _one_by_one(inputs, CoverageScan())
    got = scan_views(inputs, CAM, CoverageScan())
    assert sum(not isinstance(r, StageError) for r in got) >= 3
    assert all(_same(a, b) for a, b in zip(ref, got))


def test_the_vectorised_edge_step_is_the_step_of_each_profile():
    """_steps (the batch's) against _step (one end's) on random coverage profiles, ties and flat
    windows included: the same position, ok and crossing to the bit (both add the window's shares
    one by one, in order)."""
    from softgrasp.stages.scan.circle import _step, _steps

    rng = np.random.default_rng(0)
    for trial in range(3000):
        K = int(rng.integers(5, 40))
        c = np.clip((np.arange(K) - rng.uniform(-2, K + 2)) / rng.uniform(0.3, 4) + 0.5
                    + rng.normal(0, rng.choice([0, 0.05, 0.3]), K), 0, 1)
        if trial % 5 == 0:
            c = np.round(rng.random(K) * 4) / 4  # plateaus: equal distances to two crossings
        flip, idx0 = bool(trial % 2), int(rng.integers(-50, 5000))
        pos = idx0 + (int(rng.integers(0, K)) + 0.5 if trial % 7 == 0 else rng.uniform(-3, K + 3))
        w = float(rng.choice([1.0, 2.5, 15.0, rng.uniform(0.5, 20)]))
        method = "crossing" if trial % 6 == 0 else "coverage"
        ref = _step(c, flip, idx0, pos, w, method)
        new, ok, found = _steps(c[None, :], np.array([flip]), np.array([idx0]), np.array([pos]), w, method)
        assert bool(found[0]) == (ref is not None)
        if ref is not None:
            assert (new[0], bool(ok[0])) == ref
