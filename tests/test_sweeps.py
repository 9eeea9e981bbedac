"""Sweeps as a user runs them: multirun -> summary table, failing runs, report, launchers, seeds."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from softgrasp.__main__ import config_dir
from softgrasp.config import register_configs
from softgrasp.errors import InputError
from softgrasp.viz.recording import read_entity_paths
from softgrasp.sweeps import report
from softgrasp.sweeps.summary import collect, swept_keys

from .conftest import compose_cfg

pytestmark = pytest.mark.slow  # whole runs, sweeps and MuJoCo episodes in module fixtures

RUN = [sys.executable, "-m", "softgrasp", "run", "--multirun"]
FAST = ["n=6", "execute=dryrun", "recording.images=false"]


def sh(args, cwd: Path, timeout=180):
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=timeout)


def sweep(tmp: Path, name: str, overrides: list[str]) -> tuple[subprocess.CompletedProcess, Path]:
    out = tmp / name
    return sh(RUN + overrides + [f"hydra.sweep.dir={out}"], tmp), out


def errors(stderr: str) -> list[str]:
    """stderr without tqdm progress bars and Hydra's log lines."""
    return [ln for ln in stderr.splitlines() if ln.strip() and not ln.startswith(("capture", "["))]


@pytest.fixture(scope="module")
def basic(tmp_path_factory):
    """A 2 seeds x 2 k2 sweep with the basic launcher, noise=paper."""
    tmp = tmp_path_factory.mktemp("basic")
    p, out = sweep(tmp, "sweep", ["object=tri_prism", "noise=paper", "seed=0,1", "k2=0.001,0.01", *FAST])
    assert p.returncode == 0, p.stderr
    return p, out


@pytest.fixture(scope="module")
def joblib_sweep(tmp_path_factory):
    """n=6,8 x a good and an impossible pose on 2 joblib workers: 2 runs fail."""
    tmp = tmp_path_factory.mktemp("joblib")
    p, out = sweep(tmp, "sweep", ["hydra/launcher=cores", "hydra.launcher.n_jobs=2", "object.pose.x_mm=0,300",
                                  "n=6,8", "execute=dryrun", "recording.images=false"])
    assert p.returncode == 0, p.stderr
    return p, out


def _result(job: Path) -> dict:
    return json.loads((job / "result.json").read_text())


def test_basic_sweep_table_has_a_row_per_run_and_the_runs_values(basic):
    p, out = basic
    df = pd.read_parquet(out / "summary.parquet")
    csv = pd.read_csv(out / "summary.csv")
    assert len(df) == len(csv) == 4 and list(df.columns) == list(csv.columns)
    assert "4 ok, 0 failed" in p.stdout
    # the swept keys and the fixed overrides are columns, typed
    assert set(swept_keys(collect(out))) == {"seed", "k2"}
    assert sorted(zip(df["seed"], df["k2"])) == [(0, 0.001), (0, 0.01), (1, 0.001), (1, 0.01)]
    assert (df["noise"] == "paper").all() and (df["object"] == "tri_prism").all() and (df["n"] == 6).all()
    # one known run: its row repeats its result.json
    row = df[df["job"] == "2"].iloc[0]
    res = _result(out / "2")
    assert (row["seed"], row["k2"]) == (res["seed"], res["k2"])
    assert row["status"] == res["status"] == "ok"
    for k in ("iou", "hausdorff_mm", "J_regret", "grasp_theta_error_deg"):
        assert row[f"metrics.{k}"] == pytest.approx(res["metrics"][k], rel=1e-12)
    for k in ("theta_deg", "d_mm", "alpha_deg", "J"):
        assert row[f"grasp.{k}"] == pytest.approx(res["grasp"][k], rel=1e-12)
    assert row["grasp.contact_kinds"] == "-".join(res["grasp"]["contact_kinds"])
    assert bool(row["execute.success"]) == res["execute"]["success"]
    assert pd.isna(row["execute.friction"])  # a dry run has no friction (only execute=mujoco has the key)
    assert row["timings_ms.total"] == pytest.approx(res["timings_ms"]["total"])
    assert row["views.used"] == sum(v["status"] == "used" for v in res["views"])
    # the columns: the job, the overrides, status/error, identity, and result.json's scalar leaves
    leaves = {f"{sec}.{k}" for sec in ("metrics", "grasp", "hull", "edges", "timings_ms")
              for k, v in res[sec].items() if not isinstance(v, (list, dict))}
    leaves |= {f"execute.{k}" for k, v in res["execute"].items() if not isinstance(v, (list, dict))}
    # the corners' anchoring (edges.anchoring, a dict of result.json's edges): its scalars too
    anchoring = {f"edges.anchoring.{k}": v for k, v in res["edges"]["anchoring"].items()
                 if not isinstance(v, (list, dict))}
    assert set(anchoring) == {"edges.anchoring.sigma_deg", "edges.anchoring.spread_deg", "edges.anchoring.lines_turned"}
    for k, v in anchoring.items():
        assert (pd.isna(row[k]) and v is None) or row[k] == pytest.approx(v, rel=1e-12), k
    leaves |= set(anchoring)
    head = {"job", "job_num", "object", "noise", "seed", "k2", "n", "execute", "recording.images", "status",
            "error_type", "error", "k1", "pipeline", "scan", "segment", "execute.friction", "grasp.contact_kinds",
            "views.used", "views.skipped", "views.taken", "run_id", "softgrasp_version",
            "worker.host", "worker.pid", "worker.job_id", "worker.start_unix_s", "worker.end_unix_s"}
    plan = {c for c in df.columns if c.startswith(("execute.plan.", "execute.contact_model."))}
    assert leaves <= set(df.columns)
    assert set(df.columns) - leaves - head - plan == set(), "unexpected columns"


def test_seeds_give_different_noisy_runs_and_a_run_replays_from_its_config(basic, tmp_path):
    _, out = basic
    df = collect(out)
    a = df[(df["seed"] == 0) & (df["k2"] == 0.01)].iloc[0]
    b = df[(df["seed"] == 1) & (df["k2"] == 0.01)].iloc[0]
    ra, rb = _result(out / a["job"]), _result(out / b["job"])
    assert ra["hull"]["vertices_mm"] != rb["hull"]["vertices_mm"]
    assert a["metrics.iou"] != b["metrics.iou"]
    assert [v["theta_s_deg"] for v in ra["views"]] != [v["theta_s_deg"] for v in rb["views"]]
    # the job's .hydra/config.yaml alone reproduces it (a new process, no overrides)
    p = sh([sys.executable, "-m", "softgrasp", "run", "--config-path", str(out / b["job"] / ".hydra"),
            "--config-name", "config", f"hydra.run.dir={tmp_path}/replay"], tmp_path)
    assert p.returncode == 0, p.stderr
    again = _result(tmp_path / "replay")
    assert again["seed"] == 1 and again["run_id"] != rb["run_id"]
    np.testing.assert_allclose(again["hull"]["vertices_mm"], rb["hull"]["vertices_mm"], rtol=0, atol=1e-9)
    assert [v["theta_s_deg"] for v in again["views"]] == pytest.approx([v["theta_s_deg"] for v in rb["views"]],
                                                                        abs=1e-9)
    for k in ("theta_deg", "d_mm", "alpha_deg", "J"):
        assert again["grasp"][k] == pytest.approx(rb["grasp"][k], abs=1e-9)
    for k, v in rb["metrics"].items():
        assert again["metrics"][k] == pytest.approx(v, abs=1e-9), k


def test_joblib_sweep_records_the_failing_runs_and_keeps_the_others(joblib_sweep):
    p, out = joblib_sweep
    df = collect(out)
    assert len(df) == 4 and "2 ok, 2 failed" in p.stdout
    bad = df[df["object.pose.x_mm"] == 300]
    assert (bad["status"] == "failed").all() and bad["error"].str.contains("config key 'object.pose'").all()
    assert (bad["error_type"] == "ConfigError").all()
    good = df[df["object.pose.x_mm"] == 0]
    assert (good["status"] == "ok").all() and sorted(good["n"]) == [6, 8]
    for _, r in bad.iterrows():  # each failure is in its own result.json too
        assert _result(out / r["job"])["status"] == "failed"
    # joblib ran them in worker processes (not the launching one); the table names the worker
    assert df["worker.pid"].notna().all() and df["worker.pid"].nunique() <= 2


def test_reused_worker_writes_one_recording_per_run(joblib_sweep):
    _, out = joblib_sweep
    df = collect(out)
    shared = df.groupby("worker.pid")["job"].apply(list)
    jobs = next(js for js in shared if len(js) >= 2)  # 4 runs on 2 workers: one ran at least two
    ids = []
    for job in jobs:
        _, rec_ids = read_entity_paths(out / job / "run.rrd")
        assert rec_ids == [_result(out / job)["run_id"]]  # one recording a file, the run's own id
        ids += rec_ids
    assert len(set(ids)) == len(ids)


def test_a_sweep_where_every_run_fails_ends_non_zero(tmp_path):
    p, out = sweep(tmp_path, "sweep", ["object.pose.x_mm=300,400", *FAST])
    assert p.returncode == 1
    assert "every run of the sweep failed (2 of 2)" in p.stderr and "Traceback" not in p.stderr
    df = pd.read_parquet(out / "summary.parquet")
    assert list(df["status"]) == ["failed", "failed"]


def test_submitit_local_launcher(tmp_path):
    p, out = sweep(tmp_path, "sweep", ["hydra/launcher=slurm_local", "k2=0.001,0.01", *FAST])
    assert p.returncode == 0, p.stderr
    df = pd.read_parquet(out / "summary.parquet")
    assert list(df["status"]) == ["ok", "ok"] and sorted(df["k2"]) == [0.001, 0.01]
    assert (out / ".submitit").is_dir()
    assert df["worker.pid"].nunique() == 2  # one process a run


def test_launcher_configs_extend_the_plugins():
    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        for name, target, key, value in (("cores", "JoblibLauncher", "n_jobs", -1),
                                         ("slurm", "SlurmLauncher", "partition", "cpu"),
                                         ("slurm_local", "LocalLauncher", "cpus_per_task", 1)):
            cfg = compose(config_name="config", overrides=[f"hydra/launcher={name}"], return_hydra_config=True)
            launcher = cfg.hydra.launcher
            assert launcher._target_.endswith(target) and launcher[key] == value
            assert "launcher" not in cfg  # nothing of the launcher in the run's config
        cfg = compose(config_name="config", return_hydra_config=True)
        assert cfg.hydra.callbacks.summary._target_ == "softgrasp.sweeps.callback.SummaryCallback"
    GlobalHydra.instance().clear()


def test_slurm_example_makes_a_valid_batch_script(tmp_path, monkeypatch):
    """The SLURM config through the plugin's parameter mapping into submitit's sbatch script."""
    import submitit
    from hydra_plugins.hydra_submitit_launcher.config import BaseQueueConf
    from omegaconf import OmegaConf
    from submitit.slurm import slurm

    (tmp_path / "srun").write_text("#!/bin/sh\nexit 0\n")  # submitit insists on finding srun
    (tmp_path / "srun").chmod(0o755)
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["hydra/launcher=slurm", f"hydra.sweep.dir={tmp_path}/sw"],
                      return_hydra_config=True)
    GlobalHydra.instance().clear()
    lc = OmegaConf.to_container(cfg.hydra.launcher, resolve=True)
    lc.pop("_target_")
    # as SlurmLauncher.launch maps them (hydra_submitit_launcher/submitit_launcher.py)
    ex = submitit.AutoExecutor(cluster="slurm", folder=lc.pop("submitit_folder"),
                               slurm_max_num_timeout=lc.pop("max_num_timeout"))
    base = set(OmegaConf.structured(BaseQueueConf).keys())
    ex.update_parameters(**{k if k in base else f"slurm_{k}": v for k, v in lc.items()})
    script = slurm._make_sbatch_string(command="python -m submitit.core._submit x", folder=str(tmp_path),
                                       map_count=200, **ex._executor.parameters)
    for line in ("#SBATCH --array=0-199%64", "#SBATCH --partition=cpu", "#SBATCH --cpus-per-task=1",
                 "#SBATCH --mem=2GB", "#SBATCH --time=20", "#SBATCH --job-name=softgrasp",
                 "export OMP_NUM_THREADS=1"):
        assert line in script


def test_camera_rays_are_built_once_per_process(monkeypatch, tmp_path):
    from softgrasp.hardware.sim import render
    from softgrasp.pipeline import run_pipeline

    built = []
    real = render._CameraCache

    class Counting(real):
        def __init__(self, *a, **k):
            built.append(1)
            super().__init__(*a, **k)

    monkeypatch.setattr(render, "_CACHE", OrderedDict())
    monkeypatch.setattr(render, "_CameraCache", Counting)
    for i, extra in enumerate((["object=rect_prism"], ["object=tri_prism", "seed=1", "noise=paper"])):
        res = run_pipeline(compose_cfg([*FAST, *extra]), tmp_path / str(i), progress=False)
        assert res["status"] == "ok"
    assert len(built) == 1 and len(render._CACHE) == 1


# ------------------------------------------------------------------------------ report
def test_report_prints_groups_writes_plots_and_a_recording(basic, capsys):
    _, out = basic
    assert report.main([str(out)]) == 0
    text = capsys.readouterr().out
    assert "by seed:" in text and "by k2:" in text and "IoU" in text and "J-regret" in text
    names = {f.name for f in out.glob("*.png")}
    assert names == {"j_regret_vs_k2.png", "grasp_theta_vs_k2.png"}  # n is fixed, no physics
    assert "no plot iou_hausdorff_vs_n: n takes one value" in text
    paths, ids = read_entity_paths(out / "report.rrd")
    assert len(ids) == 1 and {"/report/summary", "/report/plots/j_regret_vs_k2"} <= set(paths)
    assert pd.read_parquet(out / "summary.parquet").shape[0] == 4


def test_report_plots_accuracy_vs_n(joblib_sweep, capsys):
    _, out = joblib_sweep
    assert report.main([str(out)]) == 0
    assert (out / "iou_hausdorff_vs_n.png").stat().st_size > 5000
    assert "by n:" in capsys.readouterr().out


def _one_error(capsys, needle: str) -> None:
    err = errors(capsys.readouterr().err)
    assert len(err) == 1 and err[0].startswith("softgrasp: error: ") and needle in err[0], err


def _job(d: Path, mode: str, over: str = "k2=0.01") -> None:
    """A job folder as Hydra leaves it: .hydra/overrides.yaml and hydra.yaml with its mode, and result.json."""
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "overrides.yaml").write_text(f"- {over}\n")
    (d / ".hydra" / "hydra.yaml").write_text(f"hydra:\n  mode: {mode}\n")
    (d / "result.json").write_text(json.dumps({"status": "ok"}))


def _day_of_single_runs(d: Path) -> None:  # outputs/<date>: a folder a run, no multirun.yaml
    for t in ("10-00-00", "10-05-00"):
        _job(d / t, "RUN")


def _day_of_sweeps(d: Path) -> None:  # outputs/multirun/<date>: a folder a sweep, each with its multirun.yaml
    for t in ("10-00-00", "11-00-00"):
        (d / t).mkdir(parents=True)
        (d / t / "multirun.yaml").write_text("hydra:\n  mode: MULTIRUN\n")
        _job(d / t / "0", "MULTIRUN")


@pytest.mark.parametrize("make,needle", [
    (_day_of_single_runs, "its 2 run folders are single runs' (Hydra's mode RUN)"),
    (_day_of_sweeps, "not a sweep but a folder of 2 sweeps (10-00-00, 11-00-00)"),
])
def test_report_refuses_a_folder_of_single_runs_or_of_several_sweeps(tmp_path, capsys, make, needle):
    """Both had been read as one sweep: the day's single runs (report wrote its table and plots into
    outputs/<date>), or every sweep of a day merged into one table."""
    d = tmp_path / "x"
    make(d)
    assert report.main([str(d)]) == 2
    _one_error(capsys, needle)
    assert not (d / "summary.parquet").exists()


@pytest.mark.parametrize("make,needle", [
    (lambda d: d.mkdir(), "the folder is empty"),
    (lambda d: None, "no such folder"),
    (lambda d: (d.mkdir(), (d / "notes.txt").write_text("x")), "not a sweep"),
    (lambda d: (d.mkdir(parents=True), (d / ".hydra").mkdir(), (d / "result.json").write_text("{}")),
     "single run, not a sweep"),
])
def test_report_refuses_what_is_not_a_sweep(tmp_path, capsys, make, needle):
    d = tmp_path / "x"
    make(d)
    assert report.main([str(d)]) == 2
    _one_error(capsys, needle)
    with pytest.raises(InputError):
        collect(d)


def test_report_usage(capsys):
    assert report.main([]) == 2
    _one_error(capsys, "usage: softgrasp report <sweep folder>")


def test_report_on_a_half_written_sweep_says_so(basic, tmp_path, capsys):
    _, src = basic
    d = tmp_path / "half"
    shutil.copytree(src, d, ignore=shutil.ignore_patterns("*.png", "summary.*", "report.rrd"))
    (d / "1" / "result.json").unlink()  # still running, or killed
    (d / "2" / "result.json").write_text('{"status": "ok", "grasp": ')  # cut short
    shutil.rmtree(d / "3")  # not started
    assert report.main([str(d)]) == 0
    cap = capsys.readouterr()
    warn = errors(cap.err)
    assert len(warn) == 1 and "half-written sweep" in warn[0]
    assert "1 of 4 runs missing" in warn[0] and "1 of 4 runs corrupt" in warn[0] and "1 of 4 runs not_started" in warn[0]
    df = pd.read_parquet(d / "summary.parquet")
    assert sorted(df["status"]) == ["corrupt", "missing", "not_started", "ok"]
    started = df[df["status"] == "not_started"].iloc[0]
    assert (started["seed"], started["k2"]) == (1, 0.01)  # known from multirun.yaml
    # nothing finished at all: an error, not an empty report
    (d / "0" / "result.json").unlink()
    (d / "2" / "result.json").unlink()
    assert report.main([str(d)]) == 2
    _one_error(capsys, "no run of this sweep has finished")


def test_the_new_groups_sweep_on_the_cores_launcher(tmp_path):
    """pipeline=, scan=, execute= are plain groups: swept on joblib workers, named in the table."""
    p, out = sweep(tmp_path, "sweep", ["hydra/launcher=cores", "hydra.launcher.n_jobs=2", "pipeline=oracle,camera",
                                       "scan=binary", "object=tri_prism", "object.pose.x_mm=9", *FAST])
    assert p.returncode == 0, p.stderr
    df = collect(out).sort_values("pipeline")
    assert list(df["pipeline"]) == ["camera", "oracle"] and set(df["status"]) == {"ok"}
    assert set(df["scan"]) == {"binary"} and set(df["execute"]) == {"dryrun"}
    cam = _result(out / df.iloc[0]["job"])
    assert {v["scan_method"] for v in cam["views"]} == {"binary"} and cam["execute"]["backend"] == "dryrun"
    oracle = _result(out / df.iloc[1]["job"])
    assert oracle["views"] == [] and oracle["metrics"]["iou"] == pytest.approx(1.0, abs=1e-12)
