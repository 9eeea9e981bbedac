import numpy as np
import pytest
from omegaconf import OmegaConf

from softgrasp.camera_model import CameraModel
from softgrasp.config import ScanConfig, SegmentConfig
from softgrasp.errors import StageError
from softgrasp.hardware.sim.render import SUBSAMPLE_OFFSETS
from softgrasp.stages.scan_circle import find_arcs, scan_view
from softgrasp.stages.segment import segment

CAM = CameraModel()
OBJ, BG = np.array([30.0, 30.0, 190.0]), np.array([150.0, 155.0, 140.0])


def sector_image(arcs_deg, colour=OBJ, r_in=40.0, r_out=110.0):
    """Red annular sectors (scan angles, clockwise from image-up), area-integrated with 16 rays/pixel."""
    h, w = CAM.height, CAM.width
    jj, ii = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    cover = np.zeros((h, w))
    for dx, dy in SUBSAMPLE_OFFSETS:
        u, v = jj + dx - CAM.cx, ii + dy - CAM.cy
        th = np.rad2deg(np.arctan2(u, -v)) % 360
        r = np.hypot(u, v)
        inside = np.zeros_like(r, bool)
        for a, b in arcs_deg:
            inside |= ((th - a) % 360 <= (b - a) % 360) & (r > r_in) & (r < r_out)
        cover += inside
    cover /= len(SUBSAMPLE_OFFSETS)
    img = cover[..., None] * colour + (1 - cover[..., None]) * BG
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def run_scan(img, **kw):
    seg = segment(img, SegmentConfig())
    return scan_view(seg.mask, seg.score, CAM, OmegaConf.structured(ScanConfig(**kw)), view=7, image_bgr=img)


@pytest.mark.parametrize("a,b", [(30.0, 47.3), (200.25, 215.0), (351.7, 8.4), (359.95, 12.0)])
def test_sector_edges_to_hundredths_of_a_degree(a, b):
    s = run_scan(sector_image([(a, b)]))
    assert np.rad2deg(s.theta_s) == pytest.approx(a % 360, abs=0.03)
    assert np.rad2deg(s.theta_e) == pytest.approx(b, abs=0.03)
    assert s.method == "coverage" and len(s.arcs_deg) == 1


def test_wrap_at_zero_keeps_the_arc_whole():
    s = run_scan(sector_image([(350.0, 10.0)]))
    assert s.width_deg == pytest.approx(20.0, abs=0.05)


def test_binary_method_is_the_papers_whole_pixel_scan():
    s = run_scan(sector_image([(30.0, 47.3)]), method="binary")
    err = abs(np.rad2deg(s.theta_s) - 30.0)
    assert 0.0 < err < 1.5  # within a pixel or two (0.82°/px), and not sub-pixel


def test_largest_arc_is_the_object_and_all_arcs_are_reported():
    s = run_scan(sector_image([(100.0, 120.0), (300.0, 305.0)]))
    assert len(s.arcs_deg) == 2
    assert np.rad2deg(s.theta_s) == pytest.approx(100.0, abs=0.05)


def test_pepper_gap_inside_the_object_is_merged():
    img = sector_image([(100.0, 109.6), (110.2, 120.0)])  # a 0.6° gap < merge_gap_deg
    s = run_scan(img)
    assert s.width_deg == pytest.approx(20.0, abs=0.1)


def test_empty_mask_is_a_clear_error():
    with pytest.raises(StageError, match=r"scan_circle, view 7: no object on the scan circle"):
        run_scan(sector_image([]))


def test_object_covering_the_whole_circle_is_a_clear_error():
    img = sector_image([(0.0, 359.999)])
    with pytest.raises(StageError, match="covers the whole scan circle"):
        run_scan(img)


def test_find_arcs_wraps():
    assert find_arcs(np.array([1, 0, 0, 1, 1], bool)) == [(3, 0)]
    assert find_arcs(np.array([0, 1, 1, 0, 1], bool)) == [(1, 2), (4, 4)]
    assert find_arcs(np.ones(3, bool)) == [(0, 2)]
