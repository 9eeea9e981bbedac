"""The device interfaces: every exit path releases the device, leaves the hand open, retreats the arm."""

from __future__ import annotations

import pytest

from softgrasp.errors import ConfigError, DeviceError
from softgrasp.hardware.base import (Arm, ArmError, DeviceNotConnectedError, DeviceRig, Hand, HandError, Pose,
                                     arm_call, device_from_config)
from softgrasp.hardware.sim.arm import SimArm
from softgrasp.hardware.sim.hand import SimHand


def test_motion_faults_are_not_camera_faults():
    # the capture stage retries (then skips) DeviceErrors; an arm or hand fault must stop the run
    assert not issubclass(ArmError, DeviceError) and not issubclass(HandError, DeviceError)
    assert issubclass(DeviceNotConnectedError, DeviceError)


def test_hand_is_left_open_on_every_exit_path():
    hand = SimHand(max_aperture_mm=120.0)
    with hand:
        hand.close(10.0)
        assert not hand.state().is_open
    assert hand.log[-1][0] == "open" and hand.log[-1][1].aperture_mm == 120.0 and not hand.is_connected
    with pytest.raises(KeyError):
        with hand:
            hand.between_mm = 40.0
            assert hand.close(10.0).holding
            raise KeyError("boom")
    assert hand.log[-1][1].is_open and not hand.is_connected
    with pytest.raises(DeviceNotConnectedError):
        hand.state()


def test_hand_refuses_what_it_cannot_do():
    with SimHand(max_aperture_mm=100.0, max_force_n=20.0) as hand:
        with pytest.raises(HandError, match="aperture 150"):
            hand.open(150.0)
        with pytest.raises(HandError, match="force limit 50"):
            hand.close(50.0)
        st = hand.close(5.0)
        assert (st.aperture_mm, st.force_n, st.is_open, st.holding) == (0.0, 0.0, False, False)


def test_arm_retreats_only_when_leaving_on_an_error():
    arm = SimArm(retreat_z_mm=250.0)
    with arm:
        assert arm.move_to(Pose(200.0, 0.0, 69.0, 90.0)) == Pose(200.0, 0.0, 69.0, 90.0)
    assert not arm.retreated and not arm.is_connected
    with pytest.raises(RuntimeError):
        with arm:
            arm.move_to(Pose(200.0, 0.0, 69.0, 90.0))
            raise RuntimeError("camera cable")
    assert arm.retreated and not arm.is_connected
    kinds = [k for k, _ in arm.trajectory]
    assert kinds[-3:] == ["move", "retreat", "retreat"]
    up, home = arm.trajectory[-2][1], arm.trajectory[-1][1]
    assert (up.x_mm, up.y_mm, up.z_mm) == (200.0, 0.0, 250.0) and home == arm.home


def test_arm_workspace_and_the_camera_offset():
    with SimArm(reach_mm=300.0, camera_offset=(10.0, 0.0, 5.0, 0.0)) as arm:
        with pytest.raises(ArmError, match="out of reach"):
            arm.move_to(Pose(400.0, 0.0, 69.0, 0.0))
        with pytest.raises(ArmError, match="hand height"):
            arm.move_to(Pose(100.0, 0.0, 2.0, 0.0))
        arm.move_to(Pose(100.0, 0.0, 69.0, 90.0), "camera")
        hand = arm.current_pose("hand")
        # the camera sits 10 mm ahead along the hand's x: at yaw 90° that is +y
        assert hand.x_mm == pytest.approx(100.0) and hand.y_mm == pytest.approx(-10.0) and hand.z_mm == 64.0
        assert arm.current_pose("camera").as_tuple() == pytest.approx((100.0, 0.0, 69.0, 90.0))


def test_arm_call_wraps_any_driver_error():
    with pytest.raises(ArmError, match=r"arm: move to view 3: TimeoutError: no ack") as e:
        with arm_call("move to view 3"):
            raise TimeoutError("no ack")
    assert isinstance(e.value.__cause__, TimeoutError)


class _BadArm(SimArm):
    def connect(self):
        raise ConnectionRefusedError("10.0.0.2:30002")


class _Rig(DeviceRig):
    def planned_poses(self, n):
        return []

    def capture(self, view, pose):
        raise NotImplementedError


def test_a_rig_whose_arm_fails_to_connect_releases_the_hand():
    rig = _Rig()
    rig.hand, rig.arm = SimHand(), _BadArm()
    with pytest.raises(ArmError, match="arm: connect: ConnectionRefusedError"):
        with rig:
            pass  # pragma: no cover
    assert not rig.hand.is_connected and rig.hand.log[-1][0] == "open"


def test_a_rig_leaving_on_an_error_retreats_and_opens():
    rig = _Rig()
    rig.hand, rig.arm = SimHand(), SimArm()
    with pytest.raises(ValueError):
        with rig:
            rig.move_arm(0, Pose(200.0, 0.0, 69.0, 90.0))
            rig.hand.close(5.0)
            raise ValueError("segmentation bug")
    assert rig.arm.retreated and not rig.arm.is_connected
    assert rig.hand.state is not None and rig.hand.log[-1][1].is_open and not rig.hand.is_connected


def test_device_from_config():
    assert device_from_config({}, "arm", Arm) is None
    assert device_from_config({"arm": {"_target_": None}}, "arm", Arm, SimArm).__class__ is SimArm
    arm = device_from_config({"arm": {"_target_": "softgrasp.hardware.sim.arm.SimArm", "reach_mm": 321}}, "arm", Arm)
    assert isinstance(arm, SimArm) and arm.reach_mm == 321.0
    with pytest.raises(ConfigError, match=r"capture\.extra\.arm': needs a mapping with a _target_"):
        device_from_config({"arm": {"reach_mm": 1}}, "arm", Arm)
    with pytest.raises(ConfigError, match=r"capture\.extra\.arm': cannot build no\.such\.Arm"):
        device_from_config({"arm": {"_target_": "no.such.Arm"}}, "arm", Arm)
    with pytest.raises(ConfigError, match="is a SimHand, not a softgrasp.hardware.base.Arm"):
        device_from_config({"arm": {"_target_": "softgrasp.hardware.sim.hand.SimHand"}}, "arm", Arm)
    with pytest.raises(ConfigError, match="cannot build"):
        device_from_config({"hand": {"_target_": "softgrasp.hardware.sim.hand.SimHand", "grip": 1}}, "hand", Hand)
