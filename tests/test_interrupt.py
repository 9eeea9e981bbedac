"""An interrupted or failing run still leaves a valid run.rrd (what was logged so far) and a
result.json whose status says what happened."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

import softgrasp.pipeline as pipeline
import softgrasp.stages.execute.mujoco as mujoco_exec
import softgrasp.stages.grasp_score as grasp_score
import softgrasp.stages.hull as hull
import softgrasp.stages.segment.redness as redness
from softgrasp.errors import StageError
from softgrasp.viz.recording import read_entity_paths

from .conftest import compose_cfg

FAST = ["object=tri_prism", "n=8", "execute=dryrun", "object.pose.x_mm=5"]


def _check_leftovers(run_dir, status: str, error_type: str) -> tuple[dict, list[str]]:
    res = json.loads((run_dir / "result.json").read_text())
    assert res["status"] == status
    assert res["error"]["type"] == error_type
    assert "total" in res["timings_ms"]
    assert not [p.name for p in run_dir.iterdir() if p.name.endswith(".tmp")]  # no half-written file
    paths, ids = read_entity_paths(run_dir / "run.rrd")
    assert ids == [res["run_id"]]
    return res, paths


@pytest.mark.slow
def test_ctrl_c_in_grasp_score_keeps_result_and_recording(tmp_path, monkeypatch):
    def interrupt(*a, **k):
        raise KeyboardInterrupt

    # (the stage scores through _score_grasp, which also hands h(θ) the boundary it scored)
    monkeypatch.setattr(grasp_score, "_score_grasp", interrupt)
    with pytest.raises(KeyboardInterrupt):
        pipeline.run_pipeline(compose_cfg(FAST), tmp_path, progress=False)
    res, paths = _check_leftovers(tmp_path, "interrupted", "KeyboardInterrupt")
    # everything before the grasp score was logged and reads back
    for p in ("/capture/image", "/segment/mask", "/scan_circle/theta_s", "/world/cones/0", "/world/cones/7"):
        assert p in paths
    assert "/world/grasp/contacts" not in paths
    # result.json holds what was done: the views and the hull, no grasp
    assert [v["status"] for v in res["views"]] == ["used"] * 8
    assert res["hull"] is not None and res["grasp"] is None


@pytest.mark.slow
def test_ctrl_c_during_capture_keeps_the_views_so_far(tmp_path, monkeypatch):
    real, calls = redness.segment, {"n": 0}

    def segment(*a, **k):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(redness, "segment", segment)
    with pytest.raises(KeyboardInterrupt):
        pipeline.run_pipeline(compose_cfg(FAST), tmp_path, progress=False)
    res, paths = _check_leftovers(tmp_path, "interrupted", "KeyboardInterrupt")
    assert "/capture/image" in paths and "/world/cones/2" in paths and "/world/cones/3" not in paths
    assert "/world/hull" not in paths
    assert res["hull"] is None


@pytest.mark.slow
def test_ctrl_c_inside_mujoco(tmp_path, monkeypatch):
    def interrupt(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(mujoco_exec, "simulate_grasp", interrupt)
    cfg = compose_cfg([o for o in FAST if not o.startswith("execute")])
    with pytest.raises(KeyboardInterrupt):
        pipeline.run_pipeline(cfg, tmp_path, progress=False)
    res, paths = _check_leftovers(tmp_path, "interrupted", "KeyboardInterrupt")
    assert res["grasp"] is not None and res["execute"] is None
    assert "/capture/image" in paths


@pytest.mark.parametrize("exc,status_type", [(RuntimeError("boom"), "RuntimeError"),
                                             (StageError("hull", "no common area"), "StageError"),
                                             (MemoryError(), "MemoryError")])
@pytest.mark.slow
def test_exception_in_a_stage_is_recorded_as_failed(tmp_path, monkeypatch, exc, status_type):
    def fail(*a, **k):
        raise exc

    monkeypatch.setattr(hull, "visual_hull", fail)
    with pytest.raises(type(exc)):
        pipeline.run_pipeline(compose_cfg(FAST), tmp_path, progress=False)
    res, paths = _check_leftovers(tmp_path, "failed", status_type)
    assert "/world/cones/7" in paths and "/world/hull" not in paths
    assert res["hull"] is None and len(res["views"]) == 8


@pytest.mark.slow
def test_sigint_to_the_cli_leaves_an_interrupted_result(tmp_path):
    """A real Ctrl-C (SIGINT) to `python -m softgrasp run` part way through the views."""
    run = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "softgrasp", "run", "object=rect_prism", "n=72", "execute=dryrun",
                          f"hydra.run.dir={run}"], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        t0 = time.monotonic()
        while not (run / "run.rrd").exists() and time.monotonic() - t0 < 60 and p.poll() is None:
            time.sleep(0.05)
        time.sleep(1.0)  # into the views
        assert p.poll() is None, p.communicate()
        os.kill(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 130
    assert "Traceback" not in err and "softgrasp: interrupted" in err
    res = json.loads((run / "result.json").read_text())
    assert res["status"] == "interrupted" and res["error"]["type"] == "KeyboardInterrupt"
    paths, ids = read_entity_paths(run / "run.rrd")
    # interrupted while the rig was still taking the views (capture comes before any per-view
    # logging): the recording holds its static set-up and reads back
    assert ids == [res["run_id"]] and "/world" in paths
    assert not [f.name for f in run.iterdir() if f.name.endswith(".tmp")]
