"""The scan against each pixel's own background colour (segment=background), and the shadow test
that must not take a dark object face of the wall's hue for a shadow."""

from __future__ import annotations

import numpy as np
import pytest

from softgrasp.pipeline import run_pipeline
from softgrasp.stages.segment.background import BackgroundSegment

from ..conftest import compose_cfg

STRIPES = ["object=rect_prism", "object.pose.x_mm=10", "object.pose.y_mm=-6", "object.pose.yaw_deg=17",
           "capture.world.wall=stripes", "capture.backgrounds=true", "n=12", "execute=dryrun",
           "recording.enabled=false"]


@pytest.mark.slow
def test_a_striped_wall_does_not_move_the_edges_when_the_background_is_known(tmp_path):
    """Stripes every 15° put a wall colour edge beside some silhouette edges: unmixed against the
    colour read beside the edge (segment=redness) an end moves by up to 0.32° over whole rows and
    0.12° with the row window (its default); against each pixel's own background colour it stays
    within 0.03° of the truth (noise=none)."""
    bg = run_pipeline(compose_cfg(STRIPES + ["segment=background"]), tmp_path / "bg", progress=False)
    red = run_pipeline(compose_cfg(STRIPES), tmp_path / "red", progress=False)
    whole = run_pipeline(compose_cfg(STRIPES + ["scan.row_window_px=null"]), tmp_path / "whole", progress=False)
    assert bg["status"] == red["status"] == whole["status"] == "ok"
    assert bg["metrics"]["bearing_error_max_deg"] < 0.04
    assert bg["metrics"]["iou_vs_exact"] >= 0.997
    # the same views without the background image: the stripes do move the edges (why it matters),
    # less where each row is summed only near its crossing (the stripe's pixels beyond it left out)
    assert whole["metrics"]["bearing_error_max_deg"] > 0.2
    assert 0.08 < red["metrics"]["bearing_error_max_deg"] < 0.6 * whole["metrics"]["bearing_error_max_deg"]


def test_a_dark_face_of_the_walls_hue_is_object_not_shadow():
    """A blue prism's shaded face (85, 36, 19) before a blue-grey wall (160, 140, 115) is darker
    along roughly the wall's colour, but its colour changes far more than a shadow's may (the
    pixels of a rendered view that a rule scaled by the darkening alone took for shadow)."""
    rng = np.random.default_rng(0)
    clean = np.full((120, 120, 3), (160, 140, 115), float)
    img = clean.copy()
    img[20:60, 30:40] = (85, 36, 19)  # the dark face
    img[20:60, 40:50] = (190, 80, 40)  # the lit face
    img[60:75, 20:60] = (96, 84, 69)  # a real shadow on the table: 0.6 x the background
    noisy = [np.clip(np.rint(a + rng.normal(0, 1.5, a.shape)), 0, 255).astype(np.uint8) for a in (img, clean)]
    seg = BackgroundSegment(shadow=True).segment(*noisy)
    assert seg.mask[21:59, 31:49].all()
    assert not seg.mask[62:73, 22:58].any()
