"""Capture: move the camera to each planned pose and take the view, with retries.

A camera that times out or returns a bad frame is retried ``retries`` times; then
the view is skipped and recorded as such, and the run goes on with the rest.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

from softgrasp.errors import DeviceError
from softgrasp.hardware.base import CaptureRig, Frame, Pose
from softgrasp.stages.base import RunContext, RunStage, View

__all__ = ["Views", "Capture", "ViewCapture", "check_frame", "capture_views", "capture_one"]

log = logging.getLogger(__name__)


@dataclass
class ViewCapture:
    view: int
    planned: Pose
    frame: Frame | None  # None when skipped
    status: str  # "captured" | "skipped"
    error: str | None = None
    attempts: int = 1


def check_frame(image, width: int, height: int, expected: str = "the camera model says") -> str | None:
    """Why a frame is unusable, or None when it is a (height, width, 3) uint8 image (``expected``: whose
    size that is, for the message)."""
    if image is None:
        return "no frame"
    if not isinstance(image, np.ndarray) or image.size == 0:
        return "empty frame"
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        return f"frame is not 8-bit colour (dtype {image.dtype}, shape {image.shape})"
    if image.shape[:2] != (height, width):
        return f"frame is {image.shape[1]}x{image.shape[0]}, {expected} {width}x{height}"
    return None


def capture_one(rig: CaptureRig, i: int, pose: Pose, retries: int, crop=None) -> ViewCapture:
    """View ``i`` from ``pose``: a bad frame or a camera fault retried ``retries`` times, then skipped.
    Any other error (an arm or hand fault, Ctrl-C) is raised.

    ``crop`` (:class:`softgrasp.stages.band.BandCrop`): the frame's image (and background) is that
    crop only — rendered so by a rig that can (``renders_box``), cut from the whole frame otherwise."""
    cam = rig.camera_model
    err = None
    boxed = crop is not None and bool(getattr(rig, "renders_box", False))
    for attempt in range(1, retries + 2):
        try:
            if boxed:
                frame = rig.capture(i, pose, box=crop.box)
                err = check_frame(frame.image, crop.x1 - crop.x0, crop.y1 - crop.y0,
                                  f"the band's crop {crop.box} asked for (renders_box)")
            else:
                frame = rig.capture(i, pose)
                err = check_frame(frame.image, cam.width, cam.height)
                if err is None and crop is not None:
                    _crop_frame(frame, crop)
        except DeviceError as e:
            frame, err = None, str(e)
        if err is None:
            return ViewCapture(i, pose, frame, "captured", attempts=attempt)
        log.warning("view %d attempt %d: %s", i, attempt, err)
    return ViewCapture(i, pose, None, "skipped", error=err, attempts=retries + 1)


def _crop_frame(frame: Frame, crop) -> None:
    """The frame's image and background cut to ``crop`` (copies: the whole frames are let go)."""
    from softgrasp.stages.band import crop_image

    whole = frame.image.shape[:2]
    frame.image = np.ascontiguousarray(crop_image(frame.image, crop))
    if frame.background is not None and frame.background.shape[:2] == whole:
        frame.background = np.ascontiguousarray(crop_image(frame.background, crop))


def capture_views(rig: CaptureRig, n: int, retries: int, progress: bool = True, crop=None) -> list[ViewCapture]:
    """Capture n views from ``rig`` (already connected); bad frames retried, then skipped.

    Any other error stops the capture and carries the views taken so far as its
    ``partial_captures`` attribute.
    """
    out: list[ViewCapture] = []
    poses = rig.planned_poses(n)
    if hasattr(rig, "prefetch"):  # a rig that can render the planned views ahead (the simulator)
        rig.prefetch(list(enumerate(poses)), None if crop is None or not getattr(rig, "renders_box", False)
                     else crop.box)
    try:
        for i, pose in enumerate(tqdm(poses, desc="capture", unit="view", disable=not progress, leave=False)):
            out.append(capture_one(rig, i, pose, retries, crop))
    except BaseException as e:
        # An arm or hand fault (or Ctrl-C) ends the capture: the views taken so far go with
        # the exception, so that the run's record still lists them.
        e.partial_captures = out
        raise
    return out


@dataclass
class Views:
    """What the capture gave: every view (skipped ones without an image), in capture order.

    n_asked: the n the run asked for; dataset: the replayed dataset, if any; dataset_views:
    view → the recorded view id, where a replayed subset's differs.
    """

    views: list[View]
    n_asked: int
    dataset: str | None = None
    dataset_views: dict[int, int] | None = None
    source: Any = None


class Capture(RunStage):
    """Build the rig named by ``capture._target_``, take the n views, release the rig.

    What the rig knows goes into the run's context: the camera model perception must use, the
    grasp plane's height, the true object and the true poses (a simulation or a dataset with
    them).  An arm or hand fault stops the capture; the views taken before it travel with the
    exception (``partial_result``) so result.json still lists them.
    """

    name = "capture"

    def __init__(self, rig_factory, capture_cfg, noise, n: int, retries: int):
        self.rig_factory, self.cfg, self.noise = rig_factory, capture_cfg, noise
        self.n, self.retries = int(n), int(retries)
        #: (scan stage, segment stage) when the view stages read only the band's crop (set by the
        #: pipeline: softgrasp/stages/band.py); the crop itself is made from the rig's camera
        self.band_stages = None
        self.crop = None
        self.band_reason: str | None = None  # why the view stages read the whole image (None: the band)

    def build_rig(self, ctx: RunContext) -> CaptureRig:
        return self.rig_factory(capture_cfg=self.cfg, camera=ctx.camera, obj=ctx.scene_object, noise=self.noise,
                                seed=int(ctx.seed))

    @property
    def policy(self) -> str:
        """``capture.policy``: uniform (the n planned poses in order) or nbv (softgrasp.pipeline._nbv)."""
        return str(self.cfg.get("policy", "uniform")) if hasattr(self.cfg, "get") else "uniform"

    def __call__(self, _: Any, ctx: RunContext) -> Views:
        rig = self.build_rig(ctx)
        if self.band_stages is not None:
            from softgrasp.stages.band import band_crop

            self.crop = band_crop(rig.camera_model, *self.band_stages)
        with rig:
            try:
                caps = capture_views(rig, self.n, self.retries, progress=ctx.progress, crop=self.crop)
            except BaseException as e:
                e.partial_result = self._views(getattr(e, "partial_captures", []), rig)
                raise
        self.into_context(rig, caps, ctx)
        heights = len(getattr(rig, "heights_mm", None) or (0,))  # n views at each height (capture.heights_mm)
        if len(caps) != self.n * heights:
            ctx.note(f"n={self.n} asked{f' at each of {heights} heights' if heights > 1 else ''}, {len(caps)} "
                     "views available from the capture backend")
        self._note_background_frames(rig, caps, ctx)
        return self._views(caps, rig)

    def _note_background_frames(self, rig: CaptureRig, caps: list[ViewCapture], ctx: RunContext) -> None:
        """``capture.background_frames`` and ``capture.view_frames`` > 1 where they do nothing are said,
        not silently ignored."""
        from softgrasp.hardware.replay import ReplayRig

        kv = int(self.cfg.get("view_frames", 1)) if hasattr(self.cfg, "get") else 1
        if kv > 1 and isinstance(rig, ReplayRig):
            ctx.note(f"capture.view_frames={kv} has no effect on a replay: it reads the views its dataset recorded")
        elif kv > 1 and not getattr(rig, "takes_view_frames", False):
            ctx.note(f"capture.view_frames={kv} has no effect: {type(rig).__name__} takes one frame a view (a rig "
                     "that combines k frames says so: takes_view_frames = True, softgrasp/hardware/base.py)")
        k = int(self.cfg.get("background_frames", 1)) if hasattr(self.cfg, "get") else 1
        if k <= 1:
            return
        if isinstance(rig, ReplayRig):
            ctx.note(f"capture.background_frames={k} has no effect on a replay: it reads the background pass its "
                     "dataset recorded")
        elif not any(c.frame is not None and c.frame.background is not None for c in caps):
            ctx.note(f"capture.background_frames={k} has no effect: no background pass was taken (capture.backgrounds="
                     "true in the simulator; capture.extra.background=pass for capture=opencv)")

    def into_context(self, rig: CaptureRig, caps: list[ViewCapture], ctx: RunContext) -> None:
        """What the rig knows, into the run's context: truth, grasp plane, camera model, its notes, true poses."""
        ctx.truth, ctx.z_mm, ctx.camera = rig.truth, float(rig.grasp_plane_z_mm), rig.camera_model
        for note in getattr(rig, "notes", None) or ():  # what the rig says about its scene (a thin object)
            ctx.note(str(note))
        true = [rig.true_pose(c.view, c.planned) for c in caps]
        ctx.true_poses = ({c.view: p for c, p in zip(caps, true)} if all(p is not None for p in true) else None)

    def view_of(self, c: ViewCapture, rig: CaptureRig) -> View:
        """A captured view as the view stages see it."""
        v = View(index=c.view, image=None if c.frame is None else c.frame.image,
                 pose=(c.frame.pose if c.frame else c.planned), camera=rig.camera_model,
                 background=None if c.frame is None else c.frame.background, planned=c.planned,
                 status=c.status, error=c.error)
        if self.crop is not None and c.frame is not None:  # the band path: the crop and its camera
            v.camera = self.crop.camera
            v.extras["crop"] = self.crop.box
        return v

    def _views(self, caps: list[ViewCapture], rig: CaptureRig, views: list[View] | None = None,
               n_asked: int | None = None) -> Views:
        views = [self.view_of(c, rig) for c in caps] if views is None else views
        ids = {c.view: int(rig.dataset_view_id(c.view)) for c in caps}
        return Views(views=views, n_asked=self.n if n_asked is None else n_asked, dataset=rig.dataset_name,
                     dataset_views={v: i for v, i in ids.items() if i != v} or None)
