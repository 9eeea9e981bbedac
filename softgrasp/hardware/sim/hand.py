"""A simulated two-finger hand: aperture, force-limited closing, state.

The grasp itself is simulated in MuJoCo (softgrasp/hardware/mujoco/hand.py); this is
the device-level hand a rig carries during capture, with the state a driver reports.
"""

from __future__ import annotations

import math

from softgrasp.hardware.base import Hand, HandError, HandState

__all__ = ["SimHand"]


class SimHand(Hand):
    """A hand whose fingers move instantly and stop on ``between_mm`` (an object's width).

    Args:
        max_aperture_mm: widest opening between the fingertips, mm.
        max_force_n: highest grip force the fingers can apply, N.
        safe_aperture_mm: the aperture the hand opens to on connect and on exit
            (default: max_aperture_mm).
    """

    def __init__(self, max_aperture_mm: float = 150.0, max_force_n: float = 40.0,
                 safe_aperture_mm: float | None = None):
        self.max_aperture_mm, self.max_force_n = float(max_aperture_mm), float(max_force_n)
        self.safe_aperture_mm = None if safe_aperture_mm is None else float(safe_aperture_mm)
        #: width of what is between the fingers, mm (None: nothing)
        self.between_mm: float | None = None
        self._state = HandState(0.0, 0.0, is_open=False)
        #: every command, with the state it left
        self.log: list[tuple[str, HandState]] = []

    def connect(self) -> None:
        super().connect()
        self.log.append(("connect", self._state))

    def open(self, aperture_mm: float) -> HandState:
        self._require_connected()
        a = float(aperture_mm)
        if not (math.isfinite(a) and 0.0 < a <= self.max_aperture_mm):
            raise HandError(f"hand: aperture {aperture_mm} mm outside (0, {self.max_aperture_mm:g}] mm")
        self._state = HandState(a, 0.0, is_open=True)
        self.log.append(("open", self._state))
        return self._state

    def close(self, force_limit_n: float) -> HandState:
        self._require_connected()
        f = float(force_limit_n)
        if not (math.isfinite(f) and 0.0 < f <= self.max_force_n):
            raise HandError(f"hand: force limit {force_limit_n} N outside (0, {self.max_force_n:g}] N")
        if self.between_mm is not None and self.between_mm < self._state.aperture_mm:
            self._state = HandState(float(self.between_mm), f, is_open=False, holding=True)
        else:
            self._state = HandState(0.0, 0.0, is_open=False, holding=False)
        self.log.append(("close", self._state))
        return self._state

    def state(self) -> HandState:
        self._require_connected()
        return self._state
