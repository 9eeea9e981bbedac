"""Killed runs and sweeps (issue 14, items 8 and 10): SIGTERM is recorded as Ctrl-C is, in a single
run and on every launcher; a cut sweep still writes its summary; grasp angles are averaged as axes;
a damaged job folder is one warning, not a phantom row; report's warning names the runs cut."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

import softgrasp.stages.hull as hull
from softgrasp.pipeline import run_pipeline
from softgrasp.results import RunResult
from softgrasp.sweeps import report, signals
from softgrasp.sweeps.summary import axial_mean_std, collect
from softgrasp.viz.recording import read_entity_paths

from .conftest import compose_cfg

ROOT = Path(__file__).resolve().parents[1]
# the run's subprocess imports this checkout's softgrasp wherever the test runs it from
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
# a run long enough to be cut in its views on any machine: ~8 s here.  n=36 took ~10 s before issue 17 and
# ~1.5 s after it, when a run could end between its recording's start and the signal; 360 views of the
# whole image (the path before issue 17) keep it in its views for seconds
SLOW_RUN = ["object=rect_prism", "n=360", "noise=paper", "execute=dryrun", "pipeline.band=whole",
            "capture.band_rays=all"]


def _start(args: list[str], cwd: Path) -> subprocess.Popen:
    # a session of its own: a signal to its group reaches the launcher and its workers, as a
    # terminal's Ctrl-C, `timeout` or a cluster's pre-emption do
    return subprocess.Popen([sys.executable, "-m", "softgrasp", "run", *args], cwd=cwd, env=ENV, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)


def _cut(p: subprocess.Popen, started, sig: int, group: bool, settle_s: float = 1.0) -> tuple[str, str]:
    """Send ``sig`` once ``started()`` is true (a run is under way) and wait for the process to end."""
    try:
        t0 = time.monotonic()
        while not started() and p.poll() is None and time.monotonic() - t0 < 240:
            time.sleep(0.05)
        time.sleep(settle_s)  # into the run's views
        assert p.poll() is None, p.communicate()
        (os.killpg if group else os.kill)(p.pid, sig)
        return p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.communicate()


def _check_cut_run(run: Path, error_type: str, recording: bool = True) -> dict:
    """A cut run's leftovers; ``recording=False``: a job cut before its recording began may have none."""
    res = json.loads((run / "result.json").read_text())
    assert res["status"] == "interrupted" and res["error"]["type"] == error_type
    if recording or (run / "run.rrd").exists():
        _, ids = read_entity_paths(run / "run.rrd")
        assert ids == [res["run_id"]]  # the recording reads back, the run's own
    assert not [f.name for f in run.iterdir() if f.name.endswith(".tmp")]
    return res


@pytest.mark.slow
def test_sigterm_to_a_run_leaves_an_interrupted_result(tmp_path):
    """`timeout` / a cluster's pre-emption: SIGTERM part way through the views."""
    run = tmp_path / "run"
    out, err = _cut(_start([*SLOW_RUN, f"hydra.run.dir={run}"], tmp_path), (run / "run.rrd").exists,
                    signal.SIGTERM, group=False)
    res = _check_cut_run(run, "Terminated")
    assert "SIGTERM" in res["error"]["message"]
    assert "Traceback" not in err and "softgrasp: stopped by SIGTERM" in err and "records it" in err


FAST = ["object=tri_prism", "n=8", "execute=dryrun", "object.pose.x_mm=5", "recording.images=false"]


@pytest.fixture
def main_handlers():
    """SIGINT / SIGTERM handled in this process as `python -m softgrasp run` does (restored after)."""
    before = signals.install("main")
    yield
    signals.restore(before)


@pytest.mark.slow
def test_sigterm_among_the_stages_is_recorded(tmp_path, monkeypatch, main_handlers):
    real = hull.visual_hull

    def visual_hull(*a, **k):
        os.kill(os.getpid(), signal.SIGTERM)  # delivered here, between two bytecodes of this stage
        return real(*a, **k)

    monkeypatch.setattr(hull, "visual_hull", visual_hull)
    with pytest.raises(signals.Terminated):
        run_pipeline(compose_cfg(FAST), tmp_path, progress=False)
    res = _check_cut_run(tmp_path, "Terminated")
    assert res["hull"] is None and [v["status"] for v in res["views"]] == ["used"] * 8


@pytest.mark.slow
def test_a_signal_while_result_json_is_written_waits_for_the_file(tmp_path, monkeypatch, main_handlers):
    real = RunResult.write

    def write(self, run_dir):
        os.kill(os.getpid(), signal.SIGTERM)  # must not cut the write: it is acted on after the run
        return real(self, run_dir)

    monkeypatch.setattr(RunResult, "write", write)
    res = run_pipeline(compose_cfg(FAST), tmp_path, progress=False)
    assert res["status"] == "ok" and json.loads((tmp_path / "result.json").read_text())["status"] == "ok"
    assert signals.pending() == signal.SIGTERM
    with pytest.raises(signals.Terminated):  # what the CLI then does between runs
        signals.raise_pending()


def _sweep_rows(out: Path) -> pd.DataFrame:
    df = pd.read_parquet(out / "summary.parquet")
    assert len(df) == 4
    return df


@pytest.mark.slow
@pytest.mark.parametrize("sig,group,code,error_type", [
    (signal.SIGINT, True, 130, "KeyboardInterrupt"),  # Ctrl-C in a terminal: the launcher and its workers
    (signal.SIGTERM, False, 143, "Terminated"),  # `kill` of the launcher alone: it passes the signal on
])
def test_a_cut_cores_sweep_records_the_cut_jobs_and_writes_its_summary(tmp_path, sig, group, code, error_type):
    out = tmp_path / "sweep"
    p = _start(["--multirun", "hydra/launcher=cores", "hydra.launcher.n_jobs=2", "seed=0,1,2,3", *SLOW_RUN,
                "recording.images=false", f"hydra.sweep.dir={out}"], tmp_path)
    recording = []
    stdout, err = _cut(p, lambda: recording.extend(out.glob("*/run.rrd")) or recording, sig, group)
    assert p.returncode == code
    assert "Traceback" not in err and "leaked semaphore" not in err, err
    df = _sweep_rows(out)
    cut = df[df["status"] == "interrupted"]
    assert len(cut) >= 1 and set(df["status"]) <= {"ok", "interrupted", "not_started"}
    # the job seen recording was cut and its run.rrd reads back; the other worker's job may have been
    # cut in its set-up, before its recording began
    assert recording[0].parent.name in set(cut["job"])
    for job in cut["job"]:
        _check_cut_run(out / job, error_type, recording=out / job == recording[0].parent)
    # jobs not begun were skipped without a folder; the table still names them by their overrides
    rest = df[df["status"] == "not_started"]
    assert rest["job"].isna().all() and sorted(df["seed"]) == [0, 1, 2, 3]
    assert f"{len(cut)} interrupted" in stdout and "table:" in stdout
    for job in cut["job"]:
        assert f"softgrasp:   job {job}: interrupted: " in stdout


@pytest.mark.slow
def test_sigterm_to_a_basic_sweep_stops_it_with_a_summary(tmp_path):
    out = tmp_path / "sweep"
    p = _start(["--multirun", "seed=0,1,2", *SLOW_RUN, "recording.images=false", f"hydra.sweep.dir={out}"], tmp_path)
    stdout, err = _cut(p, lambda: (out / "0" / "run.rrd").exists(), signal.SIGTERM, group=True)
    assert p.returncode == 143 and "Traceback" not in err, err
    df = pd.read_parquet(out / "summary.parquet")
    assert list(df["status"]) == ["interrupted", "not_started", "not_started"]
    assert list(df["job_num"]) == [0, 1, 2] and list(df["seed"]) == [0, 1, 2]
    _check_cut_run(out / "0", "Terminated")
    assert "0 ok, 0 failed, 1 interrupted, 2 not started" in stdout


@pytest.mark.slow
def test_sigterm_to_a_submitit_local_sweep(tmp_path):
    """submitit's local executor (the code path of the SLURM launcher): SIGTERM to the launcher alone
    reaches each job's process through its submitit controller."""
    out = tmp_path / "sweep"
    p = _start(["--multirun", "hydra/launcher=slurm_local", "seed=0,1", *SLOW_RUN, "recording.images=false",
                f"hydra.sweep.dir={out}"], tmp_path)
    stdout, err = _cut(p, lambda: len(list(out.glob("*/run.rrd"))) == 2, signal.SIGTERM, group=False)
    assert p.returncode == 143 and "Traceback" not in err, err
    df = pd.read_parquet(out / "summary.parquet")
    assert list(df["status"]) == ["interrupted", "interrupted"] and df["worker.pid"].nunique() == 2
    for job in df["job"]:
        _check_cut_run(out / job, "Terminated")
    assert "0 ok, 0 failed, 2 interrupted" in stdout


# a submitit task as softgrasp's: it starts (SIGINT ignored and blocked as its controller left it), waits
# for the word, installs the handlers a job's _task installs, and records what cut its "run"
_TASK = """
import os, sys, time
from pathlib import Path
d = Path(sys.argv[1])
(d / "pid").write_text(str(os.getpid()))
while not (d / "go").exists():
    time.sleep(0.01)
from softgrasp.sweeps import signals
signals.install("worker")
try:
    with signals.in_run(), signals.catching():
        time.sleep(30)
    (d / "cut").write_text("not cut")
except KeyboardInterrupt as e:
    (d / "cut").write_text(type(e).__name__)
"""


def test_ctrl_c_reaches_a_submitit_local_job_through_its_task_alone(tmp_path, capfd):
    """Issue 14.8's follow-up: a Ctrl-C of a ``slurm_local`` sweep printed one KeyboardInterrupt traceback
    a job, from submitit's controllers (a terminal signals the whole process group), which then killed
    their tasks a second later.  The controllers are now started deaf to SIGINT, their tasks keep it
    pending until softgrasp's handlers are in place, and only the task acts on it.  Here: a real
    submitit controller and a stand-in task, each sent SIGINT as the terminal would, the task still
    starting (the hardest case: the signal must wait for its handler, not be lost)."""
    from submitit.local import local

    from softgrasp.sweeps import launcher

    d = tmp_path / "task"
    d.mkdir()
    (d / "task.py").write_text(_TASK)
    handler = signal.getsignal(signal.SIGINT)
    start = launcher._start_controller_deaf_to_sigint(local.start_controller)
    controller = start(tmp_path / "submitit", command=f"{sys.executable} {d / 'task.py'} {d}", timeout_min=1)
    try:
        # this process has its own handler back, and SIGINT unblocked
        assert signal.getsignal(signal.SIGINT) is handler
        assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, set())
        t0 = time.monotonic()
        while not (d / "pid").exists() and time.monotonic() - t0 < 15:
            time.sleep(0.01)
        time.sleep(0.05)  # the pid written
        for pid in (controller.pid, int((d / "pid").read_text())):  # the terminal's Ctrl-C
            os.kill(pid, signal.SIGINT)
        time.sleep(0.2)  # what the controller did with it (it used to die at once)
        assert controller.poll() is None
        (d / "go").write_text("")
        assert controller.wait(timeout=15) == 0  # it waited for its task, which ended on its own
    finally:
        if controller.poll() is None:
            controller.kill()
    assert (d / "cut").read_text() == "KeyboardInterrupt"  # the run was cut by that Ctrl-C, after starting
    assert "Traceback" not in capfd.readouterr().err
    assert launcher._controllers[-1] is controller
    launcher._controllers.clear()


# ------------------------------------------------------------------------------ item 10, on a made sweep
THETAS = (0.06, 179.99, 179.99, 0.01)  # the issue's four runs, one grasp either side of the 0/180° wrap


def _made_sweep(d: Path, thetas=THETAS, statuses=None) -> Path:
    """A 4-seed sweep folder as Hydra's basic sweeper leaves it, with the runs' results made here."""
    statuses = statuses or ["ok"] * len(thetas)
    d.mkdir(parents=True)
    (d / "multirun.yaml").write_text(yaml.safe_dump({"hydra": {
        "sweeper": {"_target_": "hydra._internal.core_plugins.basic_sweeper.BasicSweeper", "params": None},
        "overrides": {"task": ["object=tri_prism", f"seed={','.join(str(i) for i in range(len(thetas)))}"]}}}))
    for i, (theta, status) in enumerate(zip(thetas, statuses)):
        job = d / str(i)
        (job / ".hydra").mkdir(parents=True)
        (job / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(["object=tri_prism", f"seed={i}"]))
        err = None if status == "ok" else {"type": "Terminated", "message": "stopped by SIGTERM"}
        (job / "result.json").write_text(json.dumps({
            "status": status, "error": err, "object": "tri_prism", "n": 36, "seed": i, "k1": 1.0, "k2": 0.01,
            "grasp": {"theta_deg": theta, "J": 1.0, "contact_kinds": ["edge", "edge"]},
            "metrics": {"iou": 0.9}, "timings_ms": {"total": 1000.0}, "views": []}))
    return d


def _reference_axial_mean(deg) -> float:
    """The axis φ closest to all the lines (max Σ cos 2(θ - φ)), by brute force on a 1e-4° grid."""
    phi = np.arange(0.0, 180.0, 1e-4)
    t = np.deg2rad(np.asarray(deg, float))[:, None]
    return float(phi[np.argmax(np.cos(2 * (t - np.deg2rad(phi)[None, :])).sum(0))])


def test_axial_mean_of_the_issues_four_angles():
    mean, std = axial_mean_std(THETAS)
    ref = _reference_axial_mean(THETAS)
    assert ref == pytest.approx(0.0125, abs=1e-4)
    assert mean == pytest.approx(ref, abs=1e-4)
    # the spread of four lines within 0.05° of each other, not the 1e+02 of an arithmetic std
    dev = (np.asarray(THETAS) - mean + 90.0) % 180.0 - 90.0  # each line's signed offset from the mean axis
    assert std == pytest.approx(float(np.sqrt(np.mean(dev ** 2))), rel=0.01)
    assert std < 0.05


@pytest.mark.parametrize("deg", [[10.0, 30.0], [170.0, 190.0], [-5.0, 5.0, 175.0], [90.0] * 3])
def test_axial_mean_agrees_with_the_brute_force_axis(deg):
    assert axial_mean_std(deg)[0] == pytest.approx(_reference_axial_mean(deg) % 180.0, abs=2e-4)


def test_axial_mean_of_nothing_and_of_lines_that_cancel():
    assert all(np.isnan(axial_mean_std([np.nan])))
    mean, std = axial_mean_std([0.0, 90.0])  # perpendicular lines: no mean axis
    assert np.isnan(mean) and std == np.inf


def test_report_averages_the_grasp_angle_across_the_wrap(tmp_path, capsys):
    d = _made_sweep(tmp_path / "sweep")
    report.build_report(d)
    text = capsys.readouterr().out
    head, row = text.split("whole sweep:\n", 1)[1].split("\n\n", 1)[0].splitlines()
    assert "θ axial °" in head and "0.01 ± 0.029" in row  # the axial mean 0.0125°, not 90.01 ± 1e+02
    assert "90.01" not in text


def test_report_does_not_average_different_grasps(tmp_path, capsys):
    report.build_report(_made_sweep(tmp_path / "sweep", thetas=(22.5, 67.5, 22.5, 67.5)))
    text = capsys.readouterr().out
    assert "differ (±24)" in text and "45.00" not in text  # two grasps, not a 45° one


def test_a_corrupt_overrides_file_is_one_warning_and_no_phantom_row(tmp_path, capsys):
    d = _made_sweep(tmp_path / "sweep")
    bad = d / "2" / ".hydra" / "overrides.yaml"
    bad.write_text("- object=tri_prism\n- seed=[2\n  oops: {\n")
    df = collect(d)
    assert len(df) == 4 and "not_started" not in set(df["status"])
    row = df[df["job"] == "2"].iloc[0]
    assert row["status"] == "corrupt" and row["seed"] == 2 and ".hydra/overrides.yaml" in row["error"]
    report.build_report(d)
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith(f"softgrasp: warning: {bad}: unreadable (")
    assert "job 2 is counted corrupt, its overrides read from multirun.yaml" in err[0]


def test_a_corrupt_overrides_file_without_multirun_yaml(tmp_path):
    d = _made_sweep(tmp_path / "sweep")
    (d / "multirun.yaml").unlink()
    (d / "1" / ".hydra" / "overrides.yaml").write_text("{{{")
    df = collect(d)
    assert sorted(df["status"]) == ["corrupt", "ok", "ok", "ok"] and len(df) == 4
    assert df.attrs["problems"] == [f"{d / '1' / '.hydra' / 'overrides.yaml'}: unreadable "
                                    f"({df[df['job'] == '1'].iloc[0]['error'].split(': ', 1)[1]}); "
                                    "job 1 is counted corrupt"]


def test_reports_warning_names_the_interrupted_job(tmp_path, capsys):
    d = _made_sweep(tmp_path / "sweep", statuses=["ok", "interrupted", "ok", "ok"])
    report.build_report(d)
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "half-written sweep: 1 of 4 runs interrupted (job folders 1)" in err[0]
