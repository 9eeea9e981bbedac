"""What a run and a sweep print: the execution's outcome in words, each IoU labelled, grasps
counted apart from failed runs; and what a run folder holds (no progress frames, no empty log)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from omegaconf import OmegaConf

from softgrasp.__main__ import execution_text, outcome_line
from softgrasp.stages.grasp_score import PaperCriterion, score_grasp
from softgrasp.sweeps.callback import SummaryCallback, last_outcome, reset
from softgrasp.sweeps.summary import COLLIDED, HELD, NOT_EXECUTED, SLIPPED, grasp_counts, grasp_outcome

RUN = [sys.executable, "-m", "softgrasp", "run"]
ROOT = Path(__file__).resolve().parents[1]

# result.json's execute blocks, as the stages write them (numbers of real runs)
SLIPPED_EX = {"backend": "mujoco", "simulated": True, "success": False, "held": False, "lift_mm": -46.64345,
              "slip_mm": 92.7353, "rotation_deg": 42.064, "collision_on_descent": False,
              "rejected_for_collision": False,
              "reason": "object rose -46.6 mm of the hand's 50 mm; object slipped 92.7 mm relative to the fingers"}
HELD_EX = {"backend": "mujoco", "simulated": True, "success": True, "held": True, "lift_mm": 49.87,
           "slip_mm": 0.672, "rotation_deg": 0.4, "collision_on_descent": False, "rejected_for_collision": False,
           "reason": "held: lift 49.9 mm, slip 0.67 mm, rotation 0.40°"}
COLLIDED_EX = {**SLIPPED_EX, "collision_on_descent": True, "collision_detail": ["descend: palm / object"]}
DRY_EX = {"backend": "dryrun", "simulated": False, "success": True, "reason": "dry run: the plan is feasible"}


def _result(execute, n_real=3, metrics=None) -> dict:
    return {"object": "tri_prism", "n": 36, "edges": {"n_real": n_real},
            "grasp": {"theta_deg": 67.72577, "d_mm": 41.2555, "alpha_deg": 22.7, "J": 0.89353},
            "metrics": {"iou": 0.9224, "iou_vs_exact": 0.9951, "grasp_theta_error_deg": 0.0242}
            if metrics is None else metrics, "execute": execute}


# ---------------------------------------------------------------------------- the run's line
def test_the_line_names_a_slipped_grasp_with_its_lift_and_slip():
    line = outcome_line(_result(SLIPPED_EX), lift_target_mm=50.0)
    assert line.endswith(": slipped in MuJoCo (object rose -46.6 of the hand's 50 mm, slip 92.7 mm, turn 42.1°)")
    assert "held" not in line


def test_the_line_names_a_held_grasp():
    line = outcome_line(_result(HELD_EX), lift_target_mm=50.0)
    assert line.endswith(": held in MuJoCo (object rose 49.9 of the hand's 50 mm, slip 0.67 mm)")


def test_the_line_names_a_collision_and_a_dry_run():
    assert execution_text(COLLIDED_EX, 50.0).startswith("collided on the way down in MuJoCo (object rose -46.6")
    rejected = {**HELD_EX, "success": False, "collision_on_descent": True, "rejected_for_collision": True}
    assert execution_text(rejected, 50.0).startswith("collided on the way down in MuJoCo (rejected: reject_colliding)")
    touched = {**HELD_EX, "collision_on_descent": True}
    assert execution_text(touched, 50.0).startswith("held in MuJoCo, the approach collided (")
    assert execution_text(DRY_EX) == "not executed (dry run: the plan is feasible)"
    assert execution_text(None) == "not executed (no execute stage)"


def test_each_iou_says_what_it_is_measured_against():
    line = outcome_line(_result(DRY_EX))
    assert "IoU 0.922 vs truth, 0.995 vs exact cones" in line
    oracle = outcome_line(_result(DRY_EX, metrics={"iou": 1.0}))
    assert "IoU 1.000 vs truth," in oracle and "exact cones" not in oracle
    unknown = outcome_line(_result(DRY_EX, metrics={}))  # a real rig: no truth, no IoU
    assert "IoU" not in unknown and "angle error" not in unknown


@pytest.mark.parametrize("n,words", [(0, "0 real vertices"), (1, "1 real vertex,"), (2, "2 real vertices")])
def test_real_vertices_take_the_right_number(n, words):
    assert words in outcome_line(_result(DRY_EX, n_real=n))


# ---------------------------------------------------------------------------- the sweep's count
def test_grasp_outcome_reads_result_json_and_table_rows():
    assert [grasp_outcome(e) for e in (HELD_EX, SLIPPED_EX, COLLIDED_EX, DRY_EX, None, {})] == \
        [HELD, SLIPPED, COLLIDED, NOT_EXECUTED, NOT_EXECUTED, NOT_EXECUTED]
    # a table row: pandas' missing values for the keys a dry run does not have
    assert grasp_outcome({"simulated": False, "success": True, "collision_on_descent": pd.NA}) == NOT_EXECUTED
    assert grasp_outcome({"simulated": True, "success": False, "collision_on_descent": np.nan}) == SLIPPED


def _job(sweep: Path, num: int, status: str, execute: dict | None) -> None:
    job = sweep / str(num)
    (job / ".hydra").mkdir(parents=True)
    (job / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump([f"seed={num}"]))
    res = {"status": status, "run_id": f"r{num}", "seed": num,
           "error": None if status == "ok" else {"type": "ConfigError", "message": "config key 'n': bad"}}
    if execute is not None:
        res["execute"] = execute
    (job / "result.json").write_text(json.dumps(res))


def test_a_sweep_counts_failed_grasps_apart_from_failed_runs(tmp_path, capsys):
    sweep = tmp_path / "sweep"
    for i, (status, ex) in enumerate([("ok", HELD_EX), ("ok", SLIPPED_EX), ("ok", HELD_EX), ("failed", None),
                                      ("ok", COLLIDED_EX)]):
        _job(sweep, i, status, ex)
    reset()
    SummaryCallback().on_multirun_end(OmegaConf.create({"hydra": {"sweep": {"dir": str(sweep)}}}))
    out = capsys.readouterr()
    first = out.out.splitlines()[0]
    assert first.startswith("softgrasp: sweep of 5 runs: 4 ok, 1 failed; grasps: 2 held, 1 slipped, 1 collided; ")
    assert "softgrasp:   job 3: failed: config key 'n': bad" in out.out
    assert "softgrasp:   job 1: ok, the grasp slipped: object rose -46.6 mm" in out.out
    assert "softgrasp:   job 4: ok, the grasp collided" in out.out
    assert out.err == ""  # failed grasps are no error: the sweep ends 0
    outcome = last_outcome()
    assert outcome.grasps == {HELD: 2, SLIPPED: 1, COLLIDED: 1} and not outcome.all_failed
    df = pd.read_parquet(sweep / "summary.parquet")
    assert grasp_counts(df) == outcome.grasps
    reset()


# ---------------------------------------------------------------------------- the docs' names
def _code_contact_kinds() -> set[str]:
    """The joined contact kinds the criterion gives: a triangle's face-face and vertex grasps, a square's."""
    tri = np.array([[0.0, 0.0], [67.0, 0.0], [0.0, 67.0]])
    sq = np.array([[0.0, 0.0], [40.0, 0.0], [40.0, 40.0], [0.0, 40.0]])
    kinds = set()
    for V, k2 in ((tri, 0.001), (tri, 0.01), (sq, 0.01)):
        g = score_grasp(V, np.ones(len(V), bool), 1.0, k2, PaperCriterion())
        kinds |= set(g.contact_kinds)
    return kinds


def test_the_docs_name_the_contact_kinds_the_code_writes():
    kinds = _code_contact_kinds()
    assert kinds == {"edge", "vertex"}
    joined = {f"{a}-{b}" for a in kinds for b in kinds}
    row = next(ln for ln in (ROOT / "docs" / "sweeps.md").read_text().splitlines() if "`grasp.contact_kinds`" in ln)
    named = set(re.findall(r"`([a-z]+-[a-z]+)`", row))
    assert named and named <= joined, f"docs/sweeps.md names {named - joined}, the code writes {joined}"
    summary_doc = (ROOT / "softgrasp" / "sweeps" / "summary.py").read_text().split('"""')[1]
    named_in_code = set(re.findall(r"``([a-z]+-[a-z]+)``", summary_doc))
    assert named_in_code and named_in_code <= joined


# ---------------------------------------------------------------------------- real runs
@pytest.mark.slow
def test_a_camera_run_labels_both_ious_and_writes_no_progress_frames_when_captured(tmp_path, capfd):
    """In-process (what _task calls): stderr is not a terminal here, so the capture's bar stays off."""
    from softgrasp.pipeline import run_pipeline

    from .conftest import compose_cfg

    cfg = compose_cfg(["object=tri_prism", "object.pose.x_mm=10", "n=8", "execute=dryrun",
                       "recording.images=false", "recording.plots=false"])
    res = run_pipeline(cfg, tmp_path, progress=True)
    err = capfd.readouterr().err
    assert "\r" not in err and "capture:" not in err, err
    line = outcome_line(res, float(cfg.execute.lift_mm))
    m = res["metrics"]
    assert f"IoU {m['iou']:.3f} vs truth, {m['iou_vs_exact']:.3f} vs exact cones" in line
    assert line.endswith(": not executed (dry run: the plan is feasible)")


@pytest.mark.slow
def test_a_slipping_grasp_is_named_and_the_run_still_ends_0(tmp_path):
    """The issue's case through the CLI: the triangle's face-face grasp (k2 = 0.001) at friction
    0.25 drops the object. The run is ok (exit 0); its folder has no empty log, its output no \\r."""
    run = tmp_path / "run"
    p = subprocess.run(RUN + ["object=tri_prism", "pipeline=oracle", "k2=0.001", "execute.friction=0.25",
                              "recording.plots=false", f"hydra.run.dir={run}"],
                       capture_output=True, text=True, timeout=180, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    ex = json.loads((run / "result.json").read_text())["execute"]
    assert ex["success"] is False
    line = next(ln for ln in p.stdout.splitlines() if ln.startswith("softgrasp: tri_prism"))
    assert f": slipped in MuJoCo (object rose {ex['lift_mm']:.1f} of the hand's 50 mm, slip" in line
    assert "IoU 1.000 vs truth" in line and "1 real vert" not in line
    assert "\r" not in p.stderr + p.stdout
    logs = [f for f in run.iterdir() if f.suffix == ".log"]
    assert all(f.stat().st_size > 0 for f in logs) and not (run / "__main__.log").exists()


@pytest.mark.slow
def test_a_replay_of_fewer_views_than_asked_says_so_once(tmp_path):
    """The default n=36 on an 8-view dataset: one note on screen (it was a Hydra-format WARNING and
    a note), the replay's detail in run.log."""
    p = subprocess.run(RUN + ["capture=replay", "capture.dataset=tri_prism_paper", "execute=dryrun",
                              "recording.enabled=false", "recording.plots=false", f"hydra.run.dir={tmp_path}/r"],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    screen = p.stdout + p.stderr
    assert screen.count("n=36 asked, 8 views available") == 1, screen
    assert "replaying all 8" not in screen
    assert "replaying all 8" in (tmp_path / "r" / "run.log").read_text()
