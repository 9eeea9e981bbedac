"""A simulated arm: kinematic, with a workspace, a trajectory log and a retreat.

The arm reports reaching exactly the pose it was commanded to: its encoders cannot
see its own repeatability error.  That error (``noise.pose_*``) belongs to the
simulated world and is applied by :class:`~softgrasp.hardware.sim.rig.SimRig` when it
renders the view, so the recorded poses carry it as a real arm's would.
"""

from __future__ import annotations

import math

from softgrasp.hardware.base import Arm, ArmError, Pose

__all__ = ["SimArm"]


class SimArm(Arm):
    """A kinematic arm with a cylindrical workspace around the table's origin.

    Args:
        reach_mm: largest horizontal distance of the hand from the origin, mm.
        min_z_mm: lowest hand height (above the table top), mm.
        max_z_mm: highest hand height, mm.
        retreat_z_mm: the height a retreat rises to before going home, mm.
        home: (x, y, z, yaw) of the home (parking) pose of the hand.
        camera_offset: (x, y, z, yaw) of the camera centre in the hand frame.
    """

    def __init__(self, reach_mm: float = 600.0, min_z_mm: float = 5.0, max_z_mm: float = 800.0,
                 retreat_z_mm: float = 300.0, home=(0.0, -400.0, 300.0, 0.0), camera_offset=(0.0, 0.0, 0.0, 0.0)):
        self.reach_mm, self.min_z_mm, self.max_z_mm = float(reach_mm), float(min_z_mm), float(max_z_mm)
        self.retreat_z_mm = float(retreat_z_mm)
        self.home = Pose(*(float(v) for v in home))
        self.camera_offset = Pose(*(float(v) for v in camera_offset))
        self._hand = self.home
        #: every hand pose the arm went through, with what it was doing
        self.trajectory: list[tuple[str, Pose]] = []
        self.retreated = False

    def connect(self) -> None:
        self._hand = self.home
        self.trajectory.append(("connect", self.home))
        self.retreated = False
        super().connect()

    def _check(self, hand: Pose) -> None:
        if not hand.is_finite():
            raise ArmError(f"arm: pose {hand} is not finite")
        r = math.hypot(hand.x_mm, hand.y_mm)
        if r > self.reach_mm:
            raise ArmError(f"arm: pose out of reach ({r:.1f} mm from the base axis, reach {self.reach_mm:g} mm)")
        if not (self.min_z_mm <= hand.z_mm <= self.max_z_mm):
            raise ArmError(f"arm: hand height {hand.z_mm:.1f} mm outside [{self.min_z_mm:g}, {self.max_z_mm:g}] mm")

    def move_to(self, pose: Pose, frame: str = "camera") -> Pose:
        self._require_connected()
        if frame not in ("camera", "hand"):
            raise ArmError(f"arm: unknown frame {frame!r} (camera, hand)")
        hand = self.camera_to_hand(pose) if frame == "camera" else pose
        self._check(hand)
        self._hand = hand
        self.trajectory.append(("move", hand))
        return pose  # the encoders report the commanded pose: the arm's error is invisible to it

    def current_pose(self, frame: str = "camera") -> Pose:
        self._require_connected()
        return self.hand_to_camera(self._hand) if frame == "camera" else self._hand

    def retreat(self) -> None:
        """Straight up to ``retreat_z_mm`` (clear of the object), then home."""
        self._require_connected()
        h = self._hand
        up = Pose(h.x_mm, h.y_mm, max(h.z_mm, self.retreat_z_mm), h.yaw_deg)
        for step in (up, self.home):
            self._hand = step
            self.trajectory.append(("retreat", step))
        self.retreated = True
