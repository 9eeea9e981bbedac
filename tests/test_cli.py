"""The command line as a user types it: outputs, exit codes, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

RUN = [sys.executable, "-m", "softgrasp", "run"]


def sh(args, cwd: Path, timeout=120):
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
def test_main_command_writes_result_rrd_and_config(tmp_path):
    p = sh(RUN + ["object=rect_prism", "n=12", f"hydra.run.dir={tmp_path}/run"], tmp_path)
    assert p.returncode == 0, p.stderr
    run = tmp_path / "run"
    res = json.loads((run / "result.json").read_text())
    assert res["status"] == "ok" and res["execute"]["backend"] == "mujoco"
    assert (run / "run.rrd").stat().st_size > 10_000
    assert (run / ".hydra" / "config.yaml").is_file()
    assert {"h_theta.png", "J_theta.png", "plane.png"} <= {f.name for f in (run / "plots").iterdir()}
    assert "IoU" in p.stdout


@pytest.mark.slow
def test_default_output_folder_is_outputs_date_time(tmp_path):
    p = sh(RUN + ["n=6", "execute=dryrun", "recording.images=false"], tmp_path)
    assert p.returncode == 0, p.stderr
    found = list((tmp_path / "outputs").glob("*/*/result.json"))
    assert len(found) == 1


@pytest.mark.parametrize(
    "override,needle",
    [
        ("n=1", "config key 'n'"),
        ("k2=-1", "config key 'k2'"),
        ("object=nosuch", "Could not find 'object/nosuch'"),
        ("object.pose.x_mm=300", "config key 'object.pose'"),
        ("object.colour=1", "Key 'colour' not in 'ObjectConfig'"),
        ("execute.friction=0", "config key 'execute.friction'"),
        ("n=abc", "n=abc"),
        ("capture.timeout_ms=0", "config key 'capture.timeout_ms': must be > 0"),
    ],
)
@pytest.mark.slow
def test_bad_input_is_one_line_and_non_zero(tmp_path, override, needle):
    p = sh(RUN + [override, f"hydra.run.dir={tmp_path}/run"], tmp_path)
    assert p.returncode != 0
    lines = [ln for ln in p.stderr.splitlines() if ln.strip() and not ln.startswith("capture")]
    assert len(lines) == 1, p.stderr
    assert needle in lines[0] and "Traceback" not in p.stderr


@pytest.mark.parametrize(
    "sweep,needle",
    [
        (["n=6,abc"], "in the sweep, n=abc"),
        (["k2=0.001,0.01", "object=rect_prism,nosuch"], "in the sweep, object=nosuch: In 'config': Could not find 'object/nosuch'"),
        (["k2=0.001,0.01", "objekt=x"], "Key 'objekt' not in 'Config'"),
        (["n=6,,"], "mismatched input ','"),
    ],
)
@pytest.mark.slow
def test_bad_sweep_value_is_one_line_before_any_job(tmp_path, sweep, needle):
    """Every value of every sweep is composed before Hydra starts a job (one composition
    per value, not per job): a bad one is named in one line, exit 2, no job folder."""
    p = sh(RUN + ["--multirun", *sweep, "execute=dryrun", f"hydra.sweep.dir={tmp_path}/sweep"], tmp_path)
    assert p.returncode == 2
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, p.stderr
    assert needle in lines[0] and "Traceback" not in p.stderr and ": None" not in lines[0]
    assert not (tmp_path / "sweep").exists()


def test_sweep_variants_try_each_value_once():
    from softgrasp.__main__ import _sweep_variants

    v = _sweep_variants(["k2=0.001,0.01", "object=rect_prism,tri_prism", "n=range(6,10,2)", "seed=3",
                         "object.pose.yaw_deg=glob(*)"])
    base = ["k2=0.001", "object=rect_prism", "n=6", "seed=3"]
    assert v == [(None, base), ("k2=0.01", ["k2=0.01", *base[1:]]),
                 ("object=tri_prism", ["k2=0.001", "object=tri_prism", "n=6", "seed=3"]),
                 ("n=8", ["k2=0.001", "object=rect_prism", "n=8", "seed=3"])]


@pytest.mark.slow
def test_failed_run_still_leaves_a_result(tmp_path):
    p = sh(RUN + ["object.pose.x_mm=300", f"hydra.run.dir={tmp_path}/run"], tmp_path)
    assert p.returncode == 2
    res = json.loads((tmp_path / "run" / "result.json").read_text())
    assert res["status"] == "failed" and "object.pose" in res["error"]["message"]


@pytest.mark.slow
def test_multirun_k2(tmp_path):
    p = sh(RUN + ["--multirun", "k2=0.001,0.01", "n=6", "execute=dryrun", "recording.images=false",
                  f"hydra.sweep.dir={tmp_path}/sweep"], tmp_path)
    assert p.returncode == 0, p.stderr
    results = sorted((tmp_path / "sweep").glob("*/result.json"))
    assert [json.loads(r.read_text())["k2"] for r in results] == [0.001, 0.01]


@pytest.mark.slow
def test_cfg_job_and_help(tmp_path):
    p = sh(RUN + ["--cfg", "job", "object=tri_prism"], tmp_path)
    assert p.returncode == 0 and "name: tri_prism" in p.stdout
    p = sh(RUN + ["--help"], tmp_path)
    assert p.returncode == 0 and "object: " in p.stdout


@pytest.mark.slow
def test_polygon_and_oracle_commands_of_the_issue(tmp_path):
    p = sh(RUN + ["object=polygon", "object.vertices_mm=[[0,0],[50,0],[25,40]]", "object.pose.yaw_deg=30",
                  "execute=dryrun", f"hydra.run.dir={tmp_path}/poly"], tmp_path)
    assert p.returncode == 0, p.stderr
    res = json.loads((tmp_path / "poly" / "result.json").read_text())
    assert res["edges"]["n_real"] == 3 and res["metrics"]["iou_vs_exact"] > 0.98
    p = sh(RUN + ["object=circle_column", "perception=oracle", "execute=dryrun", f"hydra.run.dir={tmp_path}/orc"],
           tmp_path)
    assert p.returncode == 0, p.stderr
    res = json.loads((tmp_path / "orc" / "result.json").read_text())
    assert res["metrics"]["iou"] == pytest.approx(1.0) and res["grasp"]["d_mm"] == pytest.approx(36.0, abs=1e-3)


@pytest.mark.slow
def test_plots_can_be_turned_off_for_big_sweeps(tmp_path):
    p = sh(RUN + ["n=6", "execute=dryrun", "recording.plots=false", f"hydra.run.dir={tmp_path}/run"], tmp_path)
    assert p.returncode == 0, p.stderr
    assert not (tmp_path / "run" / "plots").exists() and (tmp_path / "run" / "result.json").is_file()


def test_a_replay_names_the_overrides_it_does_not_read(tmp_path):
    """capture=replay takes its camera, images and truth from the dataset: camera.xi=1.2, noise=heavy and
    object=rect_prism (on the triangle's recording) had changed nothing without a word."""
    p = sh(RUN + ["capture=replay", "capture.dataset=tri_prism_paper", "camera.xi=1.2", "noise=heavy",
                  "object=rect_prism", "execute=dryrun", "recording=off", f"hydra.run.dir={tmp_path}/run"], tmp_path)
    assert p.returncode == 0, p.stderr
    res = json.loads((tmp_path / "run" / "result.json").read_text())
    note = next(n for n in res["notes"] if n.startswith("capture=replay reads"))
    assert "camera.xi=1.2, noise=heavy, object=rect_prism change nothing here" in note
    assert "capture.extra.camera=config" in note and "capture=replay reads" in p.stdout + p.stderr  # said on screen too
    p = sh(RUN + ["capture=replay", "capture.dataset=tri_prism_paper", "execute=dryrun", "recording=off",
                  f"hydra.run.dir={tmp_path}/plain"], tmp_path)
    res = json.loads((tmp_path / "plain" / "result.json").read_text())
    assert p.returncode == 0 and not any(n.startswith("capture=replay reads") for n in res["notes"])


def test_the_background_windows_old_spelling_is_noted(tmp_path):
    """scan.row_window_px=1.0 was the white prism's recipe with segment=background; since 2026-12-24 it sums only
    the rows read without a background, so on such a run it is named with the key that now does it."""
    p = sh(RUN + ["segment=background", "capture.backgrounds=true", "scan.row_window_px=1.0", "n=8", "execute=dryrun",
                  "recording=off", f"hydra.run.dir={tmp_path}/run"], tmp_path)
    assert p.returncode == 0, p.stderr
    notes = json.loads((tmp_path / "run" / "result.json").read_text())["notes"]
    said = [n for n in notes if n.startswith("scan.row_window_px=1.0: since 2026-12-24")]
    assert len(said) == 1 and "scan.background_row_window_px" in said[0]


def test_the_row_window_is_not_noted_where_it_means_what_it_says():
    from softgrasp.compose import compose_config
    from softgrasp.config import moved_key_notes

    bg = compose_config(["segment=background", "capture.backgrounds=true"])
    assert moved_key_notes(bg, ["segment=background", "scan.background_row_window_px=1.0"]) == []
    assert moved_key_notes(compose_config(["scan.row_window_px=null"]), ["scan.row_window_px=null"]) == []  # redness
    assert len(moved_key_notes(bg, ["segment=background", "scan.row_window_px=null"])) == 1
