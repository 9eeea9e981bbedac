"""A lab's own stages, from a package outside softgrasp (tests/lab_stages), plugged in by config alone."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Polygon

from softgrasp.errors import ConfigError
from softgrasp.pipeline import run_pipeline

from .conftest import compose_cfg
from .lab_stages import GreenSegment

ROOT = Path(__file__).resolve().parents[1]
BASE = ["object=tri_prism", "object.pose.x_mm=12", "object.pose.y_mm=-7", "object.pose.yaw_deg=20", "n=12",
        "execute=dryrun", "recording.enabled=false", "recording.plots=false"]


def _run(tmp_path: Path, name: str, extra: list[str]) -> dict:
    return run_pipeline(compose_cfg(BASE + extra), tmp_path / name, progress=False)


def _iou(a: dict, b: dict) -> float:
    pa, pb = Polygon(a["hull"]["vertices_mm"]), Polygon(b["hull"]["vertices_mm"])
    return pa.intersection(pb).area / pa.union(pb).area


@pytest.fixture(scope="module")
def builtin(tmp_path_factory) -> dict:
    return _run(tmp_path_factory.mktemp("builtin"), "run", [])


@pytest.mark.slow
def test_a_labs_segmentation_replaces_the_builtin_one_by_target_alone(builtin, tmp_path):
    GreenSegment.calls.clear()
    res = _run(tmp_path, "lab", ["segment._target_=tests.lab_stages.GreenSegment"])
    assert GreenSegment.calls == list(range(12))  # once per view, in order
    # the built-in option's keys it does not take are not passed, and the result says so
    assert any("GreenSegment takes no red_threshold, open_px, close_px, min_area_px" in n for n in res["notes"])
    # same images, same redness, same threshold, a noise-free render (no blobs to remove): the same hull
    assert len(res["hull"]["vertices_mm"]) == len(builtin["hull"]["vertices_mm"])
    np.testing.assert_allclose(res["hull"]["vertices_mm"], builtin["hull"]["vertices_mm"], atol=1e-6)
    assert res["status"] == "ok" and all(v["status"] == "used" for v in res["views"])


@pytest.mark.slow
def test_a_labs_scan_method_replaces_the_builtin_one(builtin, tmp_path):
    res = _run(tmp_path, "lab", ["scan._target_=tests.lab_stages.HalfMaxScan", "scan.samples=2048"])
    assert {v["scan_method"] for v in res["views"]} == {"half_max"}
    assert res["timings_ms"]["half_max_scan"] > 0 and "scan_circle" not in res["timings_ms"]
    # a half-maximum crossing on a one-ray-per-sample curve: within a few hundredths of a degree of the
    # built-in sub-pixel scan; checked against the exact-cone hull, which neither of them produced
    assert res["metrics"]["iou_vs_exact"] > 0.985
    assert _iou(res, builtin) > 0.985


@pytest.mark.slow
def test_a_stage_inserted_by_config_alone_runs_once_and_changes_nothing(tmp_path):
    log = tmp_path / "areas.txt"
    stages = ("[capture,segment,{_target_:tests.lab_stages.DropView,view:3},scan,cones,hull,"
              f"{{_target_:tests.lab_stages.HullLogger,path:'{log}'}},checks,edges,grasp,execute,metrics]")
    # the logger sees the hull stage's hull; edges turns the real corners' lines (edges.anchor_corners) and
    # intersects them again, so the hulls compared here are the unanchored ones
    res = _run(tmp_path, "lab", [f"pipeline.stages={stages}", "edges.anchor_corners=false"])
    raw = _run(tmp_path, "builtin_raw", ["edges.anchor_corners=false"])
    areas = [float(x) for x in log.read_text().split()]
    assert len(areas) == 1 and areas[0] == pytest.approx(res["hull"]["area_mm2"], rel=1e-9)
    v3 = res["views"][3]
    assert v3["status"] == "skipped" and v3["error"] == "glare_check, view 3: glare on the object"
    assert sum(v["status"] == "used" for v in res["views"]) == 11
    # 11 of the 12 builtin views: the hull can only grow, and barely
    assert raw["hull"]["area_mm2"] <= Polygon(res["hull"]["vertices_mm"]).area < 1.05 * raw["hull"]["area_mm2"]


@pytest.mark.parametrize("override, key, says", [
    ("segment._target_=mylab.nosuch.Segment", "segment._target_", "cannot import 'mylab.nosuch.Segment'"),
    ("segment._target_=tests.lab_stages.NotAStage", "segment._target_", "not a Stage"),
    ("edges._target_=softgrasp.stages.scan.CoverageScan", "edges", "CoverageScan is a view stage"),
    ("scan._target_=tests.lab_stages.HalfMaxScan", "scan.nosuch", "takes no argument 'nosuch' (it takes: samples)"),
    # found by tests/test_fuzz.py: a number where the list of stages goes was a TypeError
    ("pipeline.stages=${k1}", "pipeline.stages", "must be a list of stages (config keys or {_target_: ...}), got 1.0"),
])
@pytest.mark.slow
def test_a_wrong_target_is_refused_naming_the_key(override, key, says, tmp_path):
    extra = [override] + (["+scan.nosuch=1"] if "HalfMaxScan" in override else [])
    with pytest.raises(ConfigError) as e:
        _run(tmp_path, "bad", extra)
    assert e.value.key == key and says in str(e.value)
    assert json.loads((tmp_path / "bad" / "result.json").read_text())["status"] == "failed"


@pytest.mark.slow
def test_the_cli_refuses_a_wrong_target_in_one_line(tmp_path):
    p = subprocess.run([sys.executable, "-m", "softgrasp", "run", "segment._target_=mylab.Seg",
                        f"hydra.run.dir={tmp_path}"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert lines == ["softgrasp: error: config key 'segment._target_': cannot import 'mylab.Seg': "
                     "ModuleNotFoundError: No module named 'mylab'"]
