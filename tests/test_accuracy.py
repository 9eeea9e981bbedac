"""Issue 3's accuracy targets: six objects at random poses, n = 36, against the exact-cone hull."""

from __future__ import annotations

import numpy as np
import pytest

from softgrasp.pipeline import run_pipeline

from .conftest import compose_cfg

pytestmark = pytest.mark.slow  # whole runs, sweeps and MuJoCo episodes in module fixtures

OBJECTS = ["rect_prism", "tri_prism", "circle_column", "half_cylinder", "pentagon", "ellipse"]
CORNERS = {"rect_prism": 4, "tri_prism": 3, "circle_column": 0, "half_cylinder": 2, "pentagon": 5, "ellipse": 0}


def random_pose(name: str) -> list[str]:
    rng = np.random.default_rng(sum(map(ord, name)))  # a fixed pose per object
    x, y = rng.uniform(-25, 25, 2)
    return [f"object.pose.x_mm={x:.3f}", f"object.pose.y_mm={y:.3f}", f"object.pose.yaw_deg={rng.uniform(0, 360):.3f}"]


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = {}
    for noise in ("none", "paper"):
        for name in OBJECTS:
            cfg = compose_cfg([f"object={name}", "n=36", f"noise={noise}", "execute=dryrun",
                               "recording.enabled=false", *random_pose(name)])
            out[name, noise] = run_pipeline(cfg, tmp_path_factory.mktemp(f"{name}_{noise}"), progress=False)
    return out


@pytest.mark.parametrize("name", OBJECTS)
def test_noise_none_reaches_the_exact_cone_hull(results, name):
    m = results[name, "none"]["metrics"]
    assert m["iou_vs_exact"] >= 0.99
    assert m["max_vertex_outside_mm_vs_exact"] <= 0.5
    assert m["bearing_error_std_deg"] < 0.03  # the scan's own accuracy (docs/accuracy.md: ~0.02° needed)


@pytest.mark.parametrize("name", OBJECTS)
def test_noise_paper_stays_within_003(results, name):
    m = results[name, "paper"]["metrics"]
    assert m["iou_vs_exact"] >= 0.97


@pytest.mark.parametrize("name", OBJECTS)
@pytest.mark.parametrize("noise", ["none", "paper"])
def test_real_corners(results, name, noise):
    r = results[name, noise]
    assert r["edges"]["n_real"] == CORNERS[name]
    # no true corner and none found (circle, ellipse): both ratios undefined, null (issue 14.9)
    want = 1.0 if CORNERS[name] else None
    assert r["metrics"]["edge_precision"] == want and r["metrics"]["edge_recall"] == want
