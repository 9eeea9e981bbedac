"""End to end on simulated hardware: real numbers against what the exact cones allow."""

from __future__ import annotations

import json

import numpy as np
import pytest

from softgrasp.hardware.sim.rig import circle_poses
from softgrasp.objects import build_object
from softgrasp.pipeline import run_pipeline
from softgrasp.viz.recording import read_entity_paths

from .conftest import compose_cfg
from .helpers import angle_diff_deg, exact_limit

pytestmark = pytest.mark.slow  # whole runs, sweeps and MuJoCo episodes in module fixtures

POSE = ["object.pose.x_mm=13", "object.pose.y_mm=-8", "object.pose.yaw_deg=17"]  # off-centre: biases show
EXPECTED_CORNERS = {"rect_prism": 4, "tri_prism": 3, "circle_column": 0, "half_cylinder": 2}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for name in EXPECTED_CORNERS:
        cfg = compose_cfg([f"object={name}", "n=36", "noise=none", *POSE])
        d = tmp_path_factory.mktemp(name)
        res = run_pipeline(cfg, d, progress=False)
        poses = np.array([p.as_tuple()[:2] for p in circle_poses(cfg.capture.path, 36, 69.0)])
        out[name] = (cfg, d, res, exact_limit(build_object(cfg.object), poses, cfg.k1, cfg.k2))
    return out


@pytest.mark.parametrize("name", list(EXPECTED_CORNERS))
def test_hull_reaches_the_exact_cone_limit(runs, name):
    _, _, res, lim = runs[name]
    m = res["metrics"]
    assert res["status"] == "ok"
    assert m["iou_vs_exact"] >= 0.99  # sub-pixel scan: within 0.01 IoU of the method's limit
    assert m["max_vertex_outside_mm_vs_exact"] <= 0.5
    assert m["iou"] >= lim["iou"] - 0.01
    assert m["exact_iou"] == pytest.approx(lim["iou"], abs=1e-9)


@pytest.mark.parametrize("name", list(EXPECTED_CORNERS))
def test_real_corners_and_grasp(runs, name):
    cfg, _, res, lim = runs[name]
    m = res["metrics"]
    assert res["edges"]["n_real"] == EXPECTED_CORNERS[name]
    want = 1.0 if EXPECTED_CORNERS[name] else None  # the column: no true corner, none found (issue 14.9)
    assert m["edge_precision"] == want and m["edge_recall"] == want
    # the grasp is as good as the one planned on the exact-cone hull: its angle error
    # against the criterion's optimum on the truth is the method's own (the hull's centroid
    # is not the object's), plus at most half a degree
    assert m["grasp_theta_error_deg"] <= lim["theta_error_deg"] + 0.5
    # J-regret: the exact cones themselves leave 0.016 on the triangle (its hull's centroid
    # sits 1.4° off the line through the true corner), 0.003 on the half-cylinder
    assert m["J_regret"] <= lim["J_regret"] + 0.005


def test_result_json_schema(runs):
    _, d, res, _ = runs["rect_prism"]
    on_disk = json.loads((d / "result.json").read_text())
    for key in ("hull", "edges", "grasp", "metrics", "execute", "timings_ms", "status", "error", "views",
                "rerun_sdk_version"):
        assert key in on_disk
    assert set(on_disk["hull"]) >= {"vertices_mm", "centroid_mm"}
    assert set(on_disk["grasp"]) >= {"theta_deg", "contacts_mm", "d_mm", "alpha_deg", "J"}
    assert set(on_disk["metrics"]) >= {"iou", "hausdorff_mm", "grasp_theta_error_deg"}
    assert len(on_disk["views"]) == 36
    v = on_disk["views"][0]
    assert set(v) >= {"x_mm", "y_mm", "z_mm", "yaw_deg", "theta_s_deg", "theta_e_deg", "status"}
    assert all(s in on_disk["timings_ms"] for s in ("capture", "segment", "scan_circle", "hull", "grasp_score"))


def test_rrd_reads_back_with_rerun(runs):
    _, d, res, _ = runs["tri_prism"]
    paths, ids = read_entity_paths(d / "run.rrd")
    assert ids == [res["run_id"]]
    for p in ("/capture/image", "/segment/mask", "/scan_circle/theta_s", "/world/hull", "/world/vertices/real",
              "/world/truth", "/world/grasp/contacts", "/curves/h", "/curves/J", "/world/cones/0"):
        assert p in paths


def test_rect_grasp_is_across_the_short_side(runs):
    cfg, _, res, _ = runs["rect_prism"]
    _, _, _, lim = runs["rect_prism"]
    # closing line perpendicular to the 67 mm sides (object yaw 17°); d as on the exact-cone
    # hull, whose faces bulge where no view saw them edge-on (33 mm on the truth)
    assert angle_diff_deg(res["grasp"]["theta_deg"], 90.0 + 17.0) <= 1.0
    assert res["grasp"]["d_mm"] == pytest.approx(lim["d_mm"], abs=0.2)
    assert 33.0 <= res["grasp"]["d_mm"] < 36.0


@pytest.mark.parametrize("k2,kinds", [(0.005, ["edge", "edge"]), (0.007, ["edge", "vertex"])])
def test_oracle_triangle_switches_between_0005_and_0007(tmp_path, k2, kinds):
    cfg = compose_cfg(["object=tri_prism", "perception=oracle", f"k2={k2}", "execute=dryrun"])
    res = run_pipeline(cfg, tmp_path, progress=False)
    assert sorted(res["grasp"]["contact_kinds"]) == kinds
    assert res["metrics"]["iou"] == pytest.approx(1.0)
    assert res["metrics"]["grasp_theta_error_deg"] == pytest.approx(0.0, abs=1e-6)
