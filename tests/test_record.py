"""``python -m softgrasp record``: a dataset from any capture backend; one-line errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from softgrasp.io.dataset import read_dataset
from softgrasp.pipeline import run_pipeline
from softgrasp.tools.record import main

from .conftest import compose_cfg

DATASETS = Path(__file__).resolve().parent.parent / "datasets"


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("softgrasp: error: ")
    return err[0]


@pytest.mark.slow
def test_record_reproduces_a_shipped_dataset(tmp_path, capsys):
    """The command in datasets/README.md writes exactly the shipped tri_prism_paper."""
    out = tmp_path / "tri"
    argv = ["capture=sim", "object=tri_prism", "noise=paper", "n=8", "object.pose.x_mm=13", "object.pose.y_mm=-8",
            "object.pose.yaw_deg=17", "capture.band_rays=all", "noise.draw=image", f"out={out}"]  # as it was recorded
    assert main(argv) == 0
    assert "wrote" in capsys.readouterr().out
    new, old = read_dataset(out), read_dataset(DATASETS / "tri_prism_paper")
    assert new.camera == old.camera and new.grasp_plane_z_mm == old.grasp_plane_z_mm == 69.0
    assert [v.__dict__ for v in new.views] == [v.__dict__ for v in old.views]  # poses, true poses, files
    for i in range(len(old)):
        assert np.array_equal(new.load_image(i), old.load_image(i))
    assert np.array_equal(new.truth_cross_section_mm, old.truth_cross_section_mm)
    assert (new.truth_object, new.truth_corners, new.truth_height_mm) == ("tri_prism", [True] * 3, 138.0)
    assert new.provenance["command"] == "python -m softgrasp record " + " ".join(argv)
    assert new.provenance["backend"] == "softgrasp.hardware.sim.rig.SimRig"
    # and it is refused a second time without overwrite=true
    assert main(argv) == 2
    assert "overwrite=true" in _one_error_line(capsys)


def test_record_from_a_replay_keeps_the_truth(tmp_path, capsys):
    out = tmp_path / "half"
    assert main(["capture=replay", "capture.dataset=rect_prism_paper", "n=4", f"out={out}"]) == 0
    new, old = read_dataset(out), read_dataset(DATASETS / "rect_prism_paper")
    assert [v.view for v in new.views] == [0, 1, 2, 3]
    for v, i in zip(new.views, [0, 2, 4, 6]):
        assert (v.x_mm, v.y_mm, v.yaw_deg, v.true_pose) == (old.views[i].x_mm, old.views[i].y_mm,
                                                            old.views[i].yaw_deg, old.views[i].true_pose)
        assert np.array_equal(new.load_image(v.view), old.load_image(i))
    assert new.truth_object == "rect_prism" and new.camera == old.camera
    assert "truth: rect_prism" in capsys.readouterr().out


def test_record_writes_jpegs_on_request(tmp_path, capsys):
    out = tmp_path / "jpg"
    assert main(["capture=replay", "capture.dataset=rect_prism_paper", "n=4", "image_format=jpg",
                 "jpeg_quality=80", "jpeg_sampling=420", f"out={out}"]) == 0
    new, old = read_dataset(out), read_dataset(DATASETS / "rect_prism_paper")
    assert [v.image for v in new.views] == [f"images/{i:03d}.jpg" for i in range(4)]
    assert new.provenance["images"] == "JPEG, quality 80, chroma 4:2:0"
    for v, i in zip(new.views, [0, 2, 4, 6]):  # each image OpenCV's JPEG of the recorded one, nothing else
        ok, buf = cv2.imencode(".jpg", old.load_image(i), [cv2.IMWRITE_JPEG_QUALITY, 80,
                                                           cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
                                                           cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420])
        assert (out / v.image).read_bytes() == buf.tobytes()


@pytest.mark.slow
def test_a_jpeg_80_recording_replays_with_iou_0_98_against_the_exact_cones(tmp_path):
    """Issue 12: what an MJPG webcam gives (quality 80, chroma 4:2:2).  Measured on this scene: IoU
    against the exact-cone hull 0.9856 (lossless PNG: 0.9965; with OpenCV's 4:2:0 chroma 0.978, below
    the bar: the object's red bleeds into its neighbours' chroma at half resolution both ways)."""
    out = tmp_path / "mjpg"
    assert main(["capture=sim", "object=rect_prism", "object.pose.x_mm=10", "noise=paper", "n=12",
                 "image_format=jpg", "jpeg_quality=80", f"out={out}"]) == 0
    assert read_dataset(out).provenance["images"] == "JPEG, quality 80, chroma 4:2:2"
    res = run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={out}", "execute=dryrun",
                                    "recording.enabled=false", "recording.plots=false"]), tmp_path / "run",
                       progress=False)
    assert res["status"] == "ok" and res["n"] == 12
    assert res["metrics"]["iou_vs_exact"] >= 0.98, res["metrics"]["iou_vs_exact"]


@pytest.mark.slow
def test_skipped_views_are_left_out_and_reported(tmp_path, capsys):
    out = tmp_path / "flaky"
    argv = ["capture=replay", "capture._target_=tests.hardware.fault_backends.FlakyReplayRig",
            "capture.dataset=circle_column_paper", "n=8", "capture.retries=1", "+capture.extra.bad_views=[5]",
            f"out={out}"]
    assert main(argv) == 0
    cap = capsys.readouterr()
    assert "7 views, 1 skipped" in cap.out
    assert "view 5 skipped: frame is 640x479" in cap.err
    d = read_dataset(out)
    assert [v.view for v in d.views] == [0, 1, 2, 3, 4, 6, 7]
    assert d.provenance["skipped"][0]["view"] == 5
    # no truth without a truth-knowing backend: strip it and record again
    doc = yaml.safe_load((out / "dataset.yaml").read_text())
    del doc["truth"]
    (out / "dataset.yaml").write_text(yaml.safe_dump(doc))
    assert main(["capture=replay", f"capture.dataset={out}", "n=3", f"out={tmp_path / 'bare'}"]) == 0
    assert "no truth" in capsys.readouterr().out
    assert read_dataset(tmp_path / "bare").truth_cross_section_mm is None


@pytest.mark.parametrize("argv,needle", [
    (["capture=sim", "object=tri_prism"], "out=<folder> is required"),
    (["object=no_such_object", "out=x"], "Could not find 'object/no_such_object'"),
    (["n=2", "out=x"], "config key 'n'"),
    (["capture=replay", "capture.dataset=nope", "out=x"], "no such dataset folder"),
    (["overwrite=maybe", "out=x"], "overwrite=maybe: must be true or false"),
    (["--bogus", "out=x"], "unknown option '--bogus'"),
    (["image_format=gif", "out=x"], "image_format=gif: must be png or jpg"),
    (["image_format=jpg", "jpeg_quality=0", "out=x"], "jpeg_quality=0: must be an integer from 1 to 100"),
    (["image_format=jpg", "jpeg_quality=high", "out=x"], "jpeg_quality=high: must be an integer from 1 to 100"),
    (["image_format=jpg", "jpeg_sampling=411", "out=x"], "jpeg_sampling=411: must be 422, 420 or 444"),
    (["jpeg_quality=80", "out=x"], "jpeg_quality=80 needs image_format=jpg"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert needle in _one_error_line(capsys)
    assert not (tmp_path / "x").exists()


def test_an_unwritable_out_is_refused_before_the_capture(tmp_path, capsys, monkeypatch):
    """Found in review: out=/proc/x used to fail with a traceback after every view was
    captured (on a real rig, the whole capture lost)."""
    import softgrasp.stages.capture as capture_stage

    def no_capture(*a, **k):
        raise AssertionError("captured before checking out=")

    monkeypatch.setattr(capture_stage, "capture_views", no_capture)
    assert main(["capture=sim", "object=tri_prism", "n=4", "out=/proc/x"]) == 2
    assert "/proc/x: cannot write in /proc" in _one_error_line(capsys)
    (tmp_path / "afile").write_text("x")
    assert main(["capture=sim", "n=4", f"out={tmp_path / 'afile' / 'sub'}"]) == 2
    assert "is not a folder" in _one_error_line(capsys)


def test_refuses_a_folder_that_is_not_a_dataset(tmp_path, capsys):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    assert main(["capture=replay", "capture.dataset=rect_prism_paper", "n=3", f"out={tmp_path / 'mine'}"]) == 2
    assert "is not a softgrasp dataset" in _one_error_line(capsys)
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"


def test_the_cli_dispatches_record(tmp_path):
    p = subprocess.run([sys.executable, "-m", "softgrasp", "record", "capture=sim"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [
        "softgrasp: error: out=<folder> is required; usage: python -m softgrasp record [overrides] out=<folder> "
        "[overwrite=true] [image_format=png|jpg] [jpeg_quality=95] [jpeg_sampling=422|420|444]"]
