"""Faults, with fault-injecting backends (tests/hardware/fault_backends.py) picked up by _target_.

A camera that times out or returns a bad frame: retried capture.retries times, then the
view is skipped and recorded so; the hull is built from the rest when >= 3 remain, else
the run fails naming the views.  An arm or hand error stops the run safely (hand
opened, arm retreated) with status failed and the reason.
"""

from __future__ import annotations

import json

import pytest

from softgrasp.errors import StageError
from softgrasp.hardware.base import ArmError, HandError
from softgrasp.pipeline import run_pipeline

from ..conftest import compose_cfg
from .fault_backends import FailingArm, FailingHand, FlakyReplayRig

FLAKY = ["capture=replay", "capture._target_=tests.hardware.fault_backends.FlakyReplayRig",
         "capture.dataset=rect_prism_paper", "n=8", "execute=dryrun", "recording.images=false"]


def _result(d):
    return json.loads((d / "result.json").read_text())


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    d = tmp_path_factory.mktemp("clean")
    run_pipeline(compose_cfg(FLAKY), d, progress=False)
    return _result(d)


@pytest.mark.slow
def test_faults_within_the_retries_cost_nothing(tmp_path, clean):
    FlakyReplayRig.instances.clear()
    run_pipeline(compose_cfg([*FLAKY, "capture.retries=2", "+capture.extra.timeout_views=[2]",
                              "+capture.extra.timeout_attempts=2", "+capture.extra.bad_views=[5]",
                              "+capture.extra.bad_attempts=1"]), tmp_path, progress=False)
    res = _result(tmp_path)
    rig = FlakyReplayRig.instances[-1]
    assert rig.attempts[2] == 3 and rig.attempts[5] == 2 and rig.attempts[0] == 1
    assert all(v["status"] == "used" for v in res["views"])
    assert res["hull"] == clean["hull"] and res["grasp"] == clean["grasp"]


@pytest.mark.slow
def test_views_failing_every_retry_are_skipped_and_recorded(tmp_path, clean):
    FlakyReplayRig.instances.clear()
    run_pipeline(compose_cfg([*FLAKY, "capture.retries=1", "+capture.extra.timeout_views=[1]",
                              "+capture.extra.bad_views=[4]"]), tmp_path, progress=False)
    assert FlakyReplayRig.instances[-1].attempts[1] == 2  # 1 + capture.retries
    on_disk = _result(tmp_path)
    assert on_disk["status"] == "ok"
    views = {v["view"]: v for v in on_disk["views"]}
    assert len(views) == 8
    assert views[1]["status"] == "skipped" and "no frame within 50 ms (attempt 2)" in views[1]["error"]
    assert views[4]["status"] == "skipped" and "frame is 640x479, the camera model says 640x480" in views[4]["error"]
    assert views[1]["theta_s_deg"] is None and views[1]["x_mm"] == clean["views"][1]["x_mm"]
    assert sum(v["status"] == "used" for v in views.values()) == 6
    # the hull of 6 views circumscribes that of 8 (fewer cones cut less)
    assert on_disk["hull"]["area_mm2"] > clean["hull"]["area_mm2"]
    assert on_disk["metrics"]["iou"] < clean["metrics"]["iou"]


def test_fewer_than_three_usable_views_fail_naming_them(tmp_path):
    cfg = compose_cfg([*FLAKY, "capture.retries=0", "+capture.extra.timeout_views=[0,1,2,3]",
                       "+capture.extra.bad_views=[6,7]"])
    with pytest.raises(StageError, match="only 2 usable views, need at least 3") as e:
        run_pipeline(cfg, tmp_path, progress=False)
    # each reason once, with the views it hit (4 and 5 were used)
    assert str(e.value) == ("hull: only 2 usable views, need at least 3; fake camera: no frame within 50 ms "
                            "(attempt 1) in 4 of 8 views (views 0-3); frame is 640x479, the camera model says "
                            "640x480 in 2 of 8 views (views 6, 7)")
    on_disk = _result(tmp_path)
    assert on_disk["status"] == "failed" and on_disk["error"]["type"] == "StageError"
    assert on_disk["error"]["message"] == str(e.value)
    assert [v["status"] for v in on_disk["views"]] == ["skipped"] * 4 + ["used"] * 2 + ["skipped"] * 2


SIM = ["capture=sim", "object=rect_prism", "n=6", "execute=dryrun", "capture.supersample=false",
       "recording.images=false"]


def test_an_arm_error_stops_the_run_safely(tmp_path):
    FailingArm.instances.clear()
    FailingHand.instances.clear()
    cfg = compose_cfg([*SIM, "+capture.extra.arm._target_=tests.hardware.fault_backends.FailingArm",
                       "+capture.extra.arm.fail_at_move=3",
                       "+capture.extra.hand._target_=tests.hardware.fault_backends.FailingHand"])
    with pytest.raises(ArmError, match=r"arm: move to view 2 \(x .*\): RuntimeError: joint 4 following error"):
        run_pipeline(cfg, tmp_path, progress=False)
    on_disk = _result(tmp_path)
    assert on_disk["status"] == "failed" and on_disk["error"]["type"] == "ArmError"
    assert "joint 4 following error" in on_disk["error"]["message"]
    # the views captured before the fault are on record (found in review: views was [])
    assert [(v["view"], v["status"]) for v in on_disk["views"]] == [(0, "captured"), (1, "captured")]
    arm, hand = FailingArm.instances[-1], FailingHand.instances[-1]
    assert arm.moves == 3  # the run stopped at the failing move: no retry of a motion fault
    assert arm.retreated and [k for k, _ in arm.trajectory][-2:] == ["retreat", "retreat"]
    assert arm.trajectory[-2][1].z_mm == arm.retreat_z_mm and arm.trajectory[-1][1] == arm.home
    assert hand.log[-1][0] == "open" and hand.log[-1][1].is_open
    assert not arm.is_connected and not hand.is_connected


@pytest.mark.parametrize("mode,needle", [
    ("raise", r"hand: state before view 3: OSError: gripper serial port: no response"),
    ("closed", r"hand: not open before view 3 \(aperture 0 mm, force 4 N\)"),
])
@pytest.mark.slow
def test_a_hand_error_stops_the_run_safely(tmp_path, mode, needle):
    FailingArm.instances.clear()
    FailingHand.instances.clear()
    cfg = compose_cfg([*SIM, "+capture.extra.arm._target_=tests.hardware.fault_backends.FailingArm",
                       "+capture.extra.arm.fail_at_move=-1",
                       "+capture.extra.hand._target_=tests.hardware.fault_backends.FailingHand",
                       "+capture.extra.hand.fail_at_state=4", f"+capture.extra.hand.mode={mode}"])
    with pytest.raises(HandError, match=needle):
        run_pipeline(cfg, tmp_path, progress=False)
    on_disk = _result(tmp_path)
    assert on_disk["status"] == "failed" and on_disk["error"]["type"] == "HandError"
    arm, hand = FailingArm.instances[-1], FailingHand.instances[-1]
    assert arm.moves == 3 and arm.retreated and not arm.is_connected
    assert hand.log[-1][0] == "open" and not hand.is_connected
