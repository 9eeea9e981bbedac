"""`python -m softgrasp bench --quick`: the table's columns, bench.json, finite ratios (no timing thresholds)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from softgrasp.tools.bench import BASELINE_COLUMNS, STAGE_COLUMNS, main

STAGES = ("render", "segment", "scan", "cones", "hull", "edge filter", "grasp score", "execute (MuJoCo)",
          "rerun logging")
COMPARISONS = ("perception: whole image vs band only", "hull: polygon vs 2-D grid carving",
               "hull: polygon vs 3-D voxel carving", "grasp score: vectorised vs per-angle loop")


@pytest.mark.slow
def test_quick_bench_writes_table_and_json(tmp_path, capsys):
    out, png = tmp_path / "bench.json", tmp_path / "scaling.png"
    assert main(["--quick", "--out", str(out), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    header = [ln.split() for ln in text.splitlines() if ln.startswith("stage ") or ln.startswith("comparison ")]
    assert header[0] == list(STAGE_COLUMNS) and header[1] == list(BASELINE_COLUMNS)
    res = json.loads(out.read_text())
    assert res["quick"] is True
    assert not list(tmp_path.glob(".bench.json.*"))  # the atomic writer left no temporary file
    stages = {r["stage"] for r in res["stages"]}
    assert set(STAGES) <= stages
    for r in res["stages"]:
        assert math.isfinite(r["median_ms"]) and r["median_ms"] >= 0 and r["iqr_ms"] >= 0
    comps = {r["comparison"]: r for r in res["baselines"]}
    assert set(COMPARISONS) <= set(comps)
    for r in res["baselines"]:
        assert r["ratio"] is not None and math.isfinite(r["ratio"]) and r["ratio"] > 0, r
    # equal accuracy: the grid's cell is the one that reaches the IoU target against the polygon
    grid = comps["hull: polygon vs 2-D grid carving"]
    assert grid["iou_vs_polygon"] >= res["setup"]["iou_target"]
    assert comps["hull: polygon vs 3-D voxel carving"]["cell_mm"] == grid["cell_mm"]
    assert {t["target"] for t in res["targets"]} >= {"perception_per_view_ms", "plan_ms", "voxel_ratio", "run_s"}
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_option_is_refused(capsys):
    assert main(["--repeats", "0"]) == 2
    assert "repeats" in capsys.readouterr().err


def test_bench_times_the_pipelines_own_stage_objects():
    """The bench builds its stages as a run does (build_pipeline), so the rows time the classes the
    config names, and the grasp stage checks its lines against the run's hand (the execute stage)."""
    from softgrasp.stages.base import RunContext
    from softgrasp.tools.bench import POSE, ROWS, _compose, build_stages

    cfg = _compose(POSE)
    ctx = RunContext(camera=None, z_mm=float(cfg.capture.grasp_plane_z_mm), seed=0, capture=cfg.capture)
    built = build_stages(cfg, ctx)
    for key in ROWS:
        cls = type(built[key])
        assert f"{cls.__module__}.{cls.__qualname__}" == cfg[key]["_target_"], key
    assert ctx.hand is built["execute"]
    assert ctx.scene_object is not None


def test_band_only_path_runs_the_same_stages_on_the_crop():
    """perceive_band: the segment and scan stage objects on the crop give the whole image's angles."""
    from softgrasp.baselines.band import band_crop, band_view, perceive_band, perceive_full
    from softgrasp.hardware.sim.render import Scene, render_view
    from softgrasp.hardware.sim.rig import circle_poses
    from softgrasp.objects import build_object
    from softgrasp.pipeline import build_camera
    from softgrasp.stages.base import View, build_stage
    from softgrasp.tools.bench import POSE, _compose

    cfg = _compose(POSE)
    seg, scan = build_stage(cfg.segment, "segment"), build_stage(cfg.scan, "scan")
    cam = build_camera(cfg)
    pose = circle_poses(cfg.capture.path, 12, float(cfg.capture.grasp_plane_z_mm))[3]
    img = render_view(cam, Scene(build_object(cfg.object)), pose.as_tuple())
    crop = band_crop(cam, scan, seg)
    assert 0 < crop.fraction < 0.5
    sub = band_view(View(index=3, image=img, pose=pose, camera=cam), crop)
    assert sub.image.shape[:2] == (crop.camera.height, crop.camera.width) and sub.pose is pose
    full_scan, full_cone = perceive_full(img, cam, pose, seg, scan, view=3)
    band_scan, band_cone = perceive_band(img, crop, pose.as_tuple(), seg, scan, view=3)
    assert abs(full_scan.theta_s - band_scan.theta_s) < 1e-9 and abs(full_scan.theta_e - band_scan.theta_e) < 1e-9
    assert np.allclose(full_cone.dir_s, band_cone.dir_s, atol=1e-12) and full_cone.view == band_cone.view == 3


def test_a_sweeps_steady_rate_leaves_out_its_fixed_costs(tmp_path):
    """Two workers: their first jobs (cold) end at 10 and 11 s, then 8 jobs of 1 s each end by 15 s:
    8 runs in 4 s, the first job 4 s after the command."""
    import json

    from softgrasp.tools.bench import _steady

    t0 = 1000.0
    jobs = [(1, t0 + 4.0, t0 + 10.0), (2, t0 + 4.5, t0 + 11.0)]
    jobs += [(1, t0 + 10.0 + k, t0 + 11.0 + k) for k in range(1, 5)]  # worker 1: 11..15
    jobs += [(2, t0 + 11.0 + k, t0 + 12.0 + k) for k in range(0, 3)]  # worker 2: 11..14
    jobs += [(2, t0 + 14.0, t0 + 15.0)]
    for i, (pid, s, e) in enumerate(jobs):
        (tmp_path / str(i)).mkdir()
        (tmp_path / str(i) / "worker.json").write_text(json.dumps({"pid": pid, "start_unix_s": s, "end_unix_s": e}))
    got = _steady(tmp_path, t0)
    assert got["first_job_s"] == pytest.approx(4.0)
    assert got["steady_runs_per_s"] == pytest.approx(8 / 4.0)  # the 8 jobs started at or after 11 s, ended by 15
    assert _steady(tmp_path / "nothing", t0) == {}
