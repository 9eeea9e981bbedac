"""capture=mujoco on objects that are not prisms (issue 15): MuJoCo renders the frustum's convex pieces
in its world; each slice is measured against an exact-cone reference computed here from the frustum's
definition (tests/test_slices.py's), not from softgrasp's objects."""

from __future__ import annotations

import json

import pytest
from shapely.geometry import Polygon

import softgrasp  # noqa: F401  - before mujoco: it chooses MuJoCo's GL backend (EGL when headless)

mujoco = pytest.importorskip("mujoco")

from ..conftest import circle_positions, compose_cfg  # noqa: E402
from ..test_slices import exact_cone_hull, frustum_section, iou  # noqa: E402

pytestmark = pytest.mark.slow


def test_mujoco_renders_a_frustum_slice_by_slice(tmp_path):
    from softgrasp.pipeline import run_pipeline
    run_pipeline(compose_cfg(["capture=mujoco", "object=frustum", "capture.heights_mm=[40,80]", "n=12",
                              "segment=background", "capture.backgrounds=true", "execute=dryrun",
                              "recording.enabled=false", "recording.plots=false"]), tmp_path, progress=False)
    r = json.loads((tmp_path / "result.json").read_text())
    assert r["status"] == "ok", r["error"]
    for s in r["slices"]:
        ref = exact_cone_hull(frustum_section(s["z_mm"]), circle_positions(12))
        assert iou(Polygon(s["hull"]["vertices_mm"]), ref) >= 0.99, s["z_mm"]
        assert s["views_used"] == 12


def test_a_textured_frustum_renders_its_texture_and_is_measured(tmp_path):
    """A texture on an object that is not a prism (issue 15) is wrapped round its axis: the frustum's
    face shows the wood grain (its pixels vary, the flat colour's do not), and segment=background
    still places its slice within 0.99 IoU of the exact-cone reference (measured 0.994)."""
    import cv2
    import numpy as np

    from softgrasp.io.dataset import read_dataset
    from softgrasp.pipeline import run_pipeline
    from softgrasp.tools.record import main as record
    base = ["capture=mujoco", "object=frustum", "n=6", "capture.backgrounds=true"]
    assert record([*base, "+object.texture=wood", f"out={tmp_path / 'wood'}"]) == 0
    assert record([*base, f"out={tmp_path / 'flat'}"]) == 0
    spread = {}
    for look in ("wood", "flat"):
        ds = read_dataset(tmp_path / look)
        img, bg = ds.load_image(0).astype(float), ds.load_background(0).astype(float)
        on = np.abs(img - bg).sum(axis=2) > 60  # the object's pixels (and its shadow's edge)
        on = cv2.erode(on.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)  # well inside
        spread[look] = float(np.median(np.abs(cv2.Laplacian(img.mean(axis=2), cv2.CV_64F))[on]))
    # noise=none: the flat face's pixels are smooth (median |Laplacian| 0), the grain's are not (10.7)
    assert spread["flat"] < 1.0 and spread["wood"] > 3.0, spread
    run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={tmp_path / 'wood'}", "n=6", "segment=background",
                              "execute=dryrun", "recording.enabled=false", "recording.plots=false"]),
                 tmp_path / "run", progress=False)
    r = json.loads((tmp_path / "run" / "result.json").read_text())
    assert r["status"] == "ok", r["error"]
    (s,) = r["slices"]
    assert iou(Polygon(s["hull"]["vertices_mm"]), exact_cone_hull(frustum_section(s["z_mm"]), circle_positions(6))) >= 0.99
