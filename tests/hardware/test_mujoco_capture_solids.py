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


def test_a_texture_on_a_non_prism_is_refused_naming_the_key(tmp_path):
    from softgrasp.errors import ConfigError
    from softgrasp.pipeline import run_pipeline
    with pytest.raises(ConfigError, match="object.texture"):
        run_pipeline(compose_cfg(["capture=mujoco", "object=frustum", "+object.texture=wood", "execute=dryrun",
                                  "recording.enabled=false"]), tmp_path, progress=False)
