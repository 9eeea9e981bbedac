"""The row window on the rows read against each pixel's own background whose two colours are close in
hue (scan.background_row_window_contrast; softgrasp/stages/scan/circle.py ``hue_contrast``)."""

from __future__ import annotations

import numpy as np
import pytest

from softgrasp.errors import ConfigError
from softgrasp.stages.scan import CoverageScan
from softgrasp.stages.scan.circle import BACKGROUND_WINDOW_CONTRAST, hue_contrast, scan_view
from softgrasp.stages.segment.background import BackgroundSegment

from .test_scan_circle import CAM
from .test_scan_wide_rows import A, B, WALL, WHITE, _painted

BLUE = np.array([200.0, 80.0, 40.0])


def _reference_contrast(o, b) -> float:
    """|B|·sin θ from the angle between the two colours (an arccos, not the code's cross product)."""
    o, b = np.asarray(o, float), np.asarray(b, float)
    cos = float(o @ b) / (np.linalg.norm(o) * np.linalg.norm(b))
    return float(np.linalg.norm(b) * np.sin(np.arccos(np.clip(cos, -1.0, 1.0))))


@pytest.mark.parametrize("obj", [WHITE, BLUE, [40.0, 60.0, 200.0], [90.0, 140.0, 190.0]],
                         ids=["white", "blue", "red", "wood"])
def test_hue_contrast_is_the_backgrounds_part_across_the_objects_colour(obj):
    got = hue_contrast(np.array([obj]), np.array([WALL]))[0]
    assert got == pytest.approx(_reference_contrast(obj, WALL), rel=1e-9)


def test_the_gate_sits_between_a_white_and_a_wooden_object_before_the_off_white_wall():
    white = hue_contrast(np.array([WHITE]), np.array([WALL]))[0]
    wood = hue_contrast(np.array([[90.0, 140.0, 190.0]]), np.array([WALL]))[0]
    blue = hue_contrast(np.array([BLUE]), np.array([WALL]))[0]
    assert white < BACKGROUND_WINDOW_CONTRAST < wood < blue
    assert 15 < white < 20 and 50 < wood < 70 and blue > 150  # the module's figures: ~18, ~60, ~170


def _ends(colour, seed: int, **scan):
    clean, empty = _painted(WALL, [(A, B)], colour=colour).astype(float), _painted(WALL, []).astype(float)
    rng = np.random.default_rng(seed)
    img = np.clip(np.rint(clean + rng.normal(0, 2, clean.shape)), 0, 255).astype(np.uint8)
    bg = np.clip(np.rint(empty + rng.normal(0, 2, clean.shape)), 0, 255).astype(np.uint8)
    seg = BackgroundSegment().segment(img, bg)
    s = scan_view(seg.mask, seg.score, CAM, CoverageScan(**scan), view=7, image_bgr=img, background_bgr=seg.background)
    return s.theta_s, s.theta_e, s.method


@pytest.mark.parametrize("seed", [0, 1])
def test_a_white_object_gets_the_window_and_a_blue_one_whole_rows(seed):
    # white before the off-white wall (hue contrast ~18): the default is the window on every row ...
    assert _ends(WHITE, seed) == _ends(WHITE, seed, background_row_window_contrast=None)
    assert _ends(WHITE, seed) != _ends(WHITE, seed, background_row_window_px=None)
    # ... blue before it (~170): whole rows, as with the window off
    assert _ends(BLUE, seed) == _ends(BLUE, seed, background_row_window_px=None)
    assert _ends(BLUE, seed) != _ends(BLUE, seed, background_row_window_contrast=None)


def test_the_gate_is_checked():
    for bad in (0, -5.0, 600.0, True, "x"):
        with pytest.raises(ConfigError, match="background_row_window_contrast"):
            CoverageScan(background_row_window_contrast=bad)
    assert CoverageScan(background_row_window_contrast=None).background_row_window_contrast is None


def test_an_edges_object_colour_leaves_out_the_rows_without_object_pixels():
    from softgrasp.stages.scan.circle import _edge_medians

    white, inf = [235.0, 235.0, 235.0], [np.inf] * 3  # (_median's +inf: a row with no pixel on its object side)
    values = np.array([white, inf, inf, white, [40.0, 60.0, 200.0]])
    got = _edge_medians(values, np.array([0, 0, 0, 1, 2]), 4)
    np.testing.assert_array_equal(got[:3], [white, white, [40.0, 60.0, 200.0]])
    assert np.isnan(got[3]).all()  # an edge with no row
