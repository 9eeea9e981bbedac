"""The simulated rig: an arm with pose error carrying the rendered omnidirectional camera.

The rig is made of devices (softgrasp/hardware/base.py): a :class:`SimArm` and a
:class:`SimHand` by default, or a lab's own arm / hand driver named by
``capture.extra.arm._target_`` / ``capture.extra.hand._target_`` (hardware in the
loop with a simulated camera).  The hand is opened on connect and checked open
before every view; on any error the arm retreats and the hand opens.
"""

from __future__ import annotations

import os

import cv2
import numpy as np

from softgrasp.camera.model import CameraModel
from softgrasp.errors import ConfigError
from softgrasp.objects import SceneObject
from softgrasp.rows import put_rows
from softgrasp.hardware.base import Arm, DeviceRig, Frame, Hand, Pose, device_from_config, view_heights
from softgrasp.hardware.sim.arm import SimArm
from softgrasp.hardware.sim.hand import SimHand
from softgrasp.hardware.sim.render import Scene, empty_scene, render_view

__all__ = ["SimRig", "circle_poses", "apply_image_noise", "median_frame"]


#: the smallest object a simulated run accepts: its largest width, in pixels of the scan curve at
#: its far side from the camera (below one, no view sees more than a pixel of it)
MIN_SIZE_PX = 1.0
#: below this IoU of the exact-cone hull of the planned views against the object, the run says in a
#: note that the views cannot resolve the object (a thin sliver: the view spacing sets its hull)
RESOLVABLE_IOU = 0.5


def _widths(poly: np.ndarray) -> list[float]:
    """Caliper widths (mm) of a polygon (K, 2) across each edge direction of its convex hull."""
    from shapely.geometry import MultiPoint

    hull = np.asarray(MultiPoint([tuple(p) for p in np.asarray(poly, float)]).convex_hull.exterior.coords)[:-1]
    out = []
    for i in range(len(hull)):
        e = hull[(i + 1) % len(hull)] - hull[i]
        ln = float(np.hypot(*e))
        if ln > 0:
            proj = (hull - hull[i]) @ (np.array([-e[1], e[0]]) / ln)
            out.append(float(proj.max() - proj.min()))
    return out or [0.0]


def min_width_mm(poly: np.ndarray) -> float:
    """The smallest caliper width (mm) of a polygon (K, 2)."""
    return min(_widths(poly))


def max_width_mm(poly: np.ndarray) -> float:
    """The largest width (mm) of a polygon (K, 2): its diameter."""
    p = np.asarray(poly, float)
    return float(np.max(np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1)))) if len(p) else 0.0


def circle_poses(path, n: int, z_mm: float) -> list[Pose]:
    """n poses on the path circle; yaw faces the centre (as an arm circling it would) or is fixed."""
    cx, cy = (float(v) for v in path.center_mm)
    arc = float(path.arc_deg)
    if abs(arc - 360.0) < 1e-9:
        ang = float(path.start_deg) + np.arange(n) * 360.0 / n
    else:
        ang = np.linspace(float(path.start_deg), float(path.start_deg) + arc, n)
    out = []
    for a in ang:
        x = cx + float(path.radius_mm) * np.cos(np.deg2rad(a))
        y = cy + float(path.radius_mm) * np.sin(np.deg2rad(a))
        # forward (image-up) is +y at yaw 0; facing the centre means forward = a + 180°.
        yaw = (a + 90.0) if path.yaw_mode == "face_center" else float(path.fixed_yaw_deg)
        out.append(Pose(x, y, z_mm, float((yaw + 180.0) % 360.0 - 180.0)))
    return out


def blur_reach_px(noise) -> int:
    """How far (px) the optical blur of ``noise`` reads from a pixel: OpenCV's kernel for a float
    image is 2·ceil(4σ)+1 wide (0 without blur)."""
    s = float(noise.blur_sigma_px)
    return int(np.ceil(4 * s)) + 1 if s > 0 else 0


def _stream_rows(bitgen: np.random.PCG64, start: np.ndarray, count: int) -> np.ndarray:
    """(len(start), count) uniforms [0, 1) of one stream: row i holds the draws start[i] … start[i] + count
    − 1 (increasing, non-overlapping).  PCG64 jumps ahead exactly (one 64-bit draw a double), so a part
    of the image draws only its own numbers."""
    gen = np.random.Generator(bitgen)
    start = np.asarray(start, np.int64)
    if len(start) > 1 and np.all(np.diff(start) == count):  # contiguous rows (the whole width): one draw
        return gen.random(len(start) * count).reshape(len(start), count)
    out, pos = np.empty((len(start), count)), 0
    for i, s0 in enumerate(start.tolist()):
        bitgen.advance(s0 - pos)
        out[i] = gen.random(count)
        pos = s0 + count
    return out


def _box_muller(u: np.ndarray) -> np.ndarray:
    """(..., 2) float32 standard normals from (..., 2) uniforms [0, 1): r·cos a, r·sin a with
    r = sqrt(−2 ln(1 − u₀)) (1 − u₀ in (0, 1]) and a = 2π u₁, in float32 (the noise is added in float32)."""
    r = np.sqrt(np.float32(-2.0) * np.log((1.0 - u[..., 0]).astype(np.float32)))
    a = np.float32(2 * np.pi) * u[..., 1].astype(np.float32)
    z = np.empty(u.shape, np.float32)
    np.multiply(r, np.cos(a), out=z[..., 0])
    np.multiply(r, np.sin(a), out=z[..., 1])
    return z


def _gaussian_box(bitgen: np.random.PCG64, box: tuple, W: int) -> np.ndarray:
    """(y1 − y0, x1 − x0, 3) float32 standard normals: the box's part of an image (H, W, 3) of them, value
    e = (y·W + x)·3 + c made by Box–Muller from the stream's uniforms 2⌊e/2⌋ and 2⌊e/2⌋ + 1 (cos for
    even e, sin for odd): any part of the image draws what the whole image has there.  (numpy's
    normal() consumes a variable count of draws: a crop would have to draw the whole image.)"""
    x0, y0, x1, y1 = box
    first = (np.arange(y0, y1, dtype=np.int64) * W + x0) * 3  # each row's first value
    if x0 == 0 and x1 == W and W % 2 == 0:  # whole rows of an even width: one run of whole pairs
        u = _stream_rows(bitgen, first[:1], (y1 - y0) * W * 3)[0]
        return _box_muller(u.reshape(-1, 2)).reshape(y1 - y0, W, 3)
    n_pairs = (x1 - x0) * 3 // 2 + 1  # enough for the row's values from its first value's pair on
    u = _stream_rows(bitgen, 2 * (first // 2), 2 * n_pairs).reshape(len(first), n_pairs, 2)
    z, k = _box_muller(u).reshape(len(first), 2 * n_pairs), (x1 - x0) * 3
    odd = first % 2  # where in its pair each row's first value falls (the same for every row when W is even)
    if len(first) and np.all(odd == odd[0]):
        return z[:, int(odd[0]):int(odd[0]) + k].reshape(y1 - y0, x1 - x0, 3)
    return np.take_along_axis(z, odd[:, None] + np.arange(k)[None, :], axis=1).reshape(y1 - y0, x1 - x0, 3)


def apply_image_noise(img: np.ndarray, noise, rng: np.random.Generator, box: tuple | None = None,
                      whole: tuple[int, int] | None = None) -> np.ndarray:
    """Blur, Gaussian pixel noise and salt-and-pepper on a float BGR image -> uint8.

    ``box`` (x0, y0, x1, y1) and ``whole`` (H, W): ``img`` is that part of an image of size ``whole``
    (grown by :func:`blur_reach_px` on every side the image has, when blurred: ``box`` is then the
    part returned, in whole-image pixels, and ``img`` covers ``box`` grown and clipped); the result is
    bit for bit that part of the whole image's: the same blur there and the same random numbers.

    ``noise.draw``: ``rows`` (the default) draws the pixel noise and the salt-and-pepper from streams
    addressed by pixel (:func:`_gaussian_box`; a pixel is salt or pepper where its uniform is below
    salt_pepper, pepper in the lower half), so a crop draws only its own numbers (a 231×231 crop:
    1–2 ms instead of 16 ms a view); ``image`` is the draw before issue 17 (numpy's normal() and
    random() for the whole image, in order, and the crop's taken): the pinned references use it.
    """
    if box is None:
        (H, W), box = img.shape[:2], (0, 0, img.shape[1], img.shape[0])
    else:
        H, W = whole
    x0, y0, x1, y1 = box
    r = blur_reach_px(noise)
    gx0, gy0 = max(x0 - r, 0), max(y0 - r, 0)
    out = img
    if noise.blur_sigma_px > 0:
        out = cv2.GaussianBlur(out, (0, 0), float(noise.blur_sigma_px))
    out = out[y0 - gy0:y1 - gy0, x0 - gx0:x1 - gx0]
    draw = str(noise.get("draw", "rows")) if hasattr(noise, "get") else "rows"
    if draw not in ("rows", "image"):
        raise ConfigError("noise.draw", f"is rows or image, got {draw!r}")
    if draw == "rows":
        if not (noise.pixel_sigma > 0 or noise.salt_pepper > 0):
            return np.clip(np.rint(out), 0, 255).astype(np.uint8)
        keys = rng.integers(0, 2 ** 63, size=2)  # the view's two streams: pixel noise, salt and pepper
        if noise.pixel_sigma > 0:
            out = out + np.float32(noise.pixel_sigma) * _gaussian_box(np.random.PCG64(int(keys[0])), box, W)
        out = np.clip(np.rint(out), 0, 255).astype(np.uint8)
        if noise.salt_pepper > 0:
            p = float(noise.salt_pepper)
            u = _stream_rows(np.random.PCG64(int(keys[1])), np.arange(y0, y1, dtype=np.int64) * W + x0, x1 - x0)
            px = out.reshape(-1, 3)  # (a boolean mask over the pixels of an (h, w, 3) array is numpy's slow path)
            put_rows(px, np.flatnonzero((u >= p / 2) & (u < p)), 255)
            put_rows(px, np.flatnonzero(u < p / 2), 0)
        return out
    if noise.pixel_sigma > 0:
        out = out + rng.normal(0.0, float(noise.pixel_sigma), (H, W, 3)).astype(np.float32)[y0:y1, x0:x1]
    out = np.clip(np.rint(out), 0, 255).astype(np.uint8)
    if noise.salt_pepper > 0:
        m = rng.random((H, W)) < float(noise.salt_pepper)
        vals = np.where(rng.random(int(m.sum())) < 0.5, 0, 255).astype(np.uint8)
        at = np.flatnonzero(m)
        yy, xx = np.divmod(at, W)
        inside = (yy >= y0) & (yy < y1) & (xx >= x0) & (xx < x1)
        out[yy[inside] - y0, xx[inside] - x0] = vals[inside][:, None]
    return out


def median_frame(frames: list[np.ndarray]) -> np.ndarray:
    """The per-pixel median of same-sized uint8 frames, rounded to uint8 (half to even, as ``np.rint``)."""
    if len(frames) == 1:
        return frames[0]
    return np.rint(np.median(np.stack(frames), axis=0)).astype(np.uint8)


class SimRig(DeviceRig):
    """Renders the object through the true camera from the true pose; reports noisy ones.

    Pose noise is the arm's error: the image is taken from where the arm really is,
    the reported pose is the commanded one plus nothing (the arm believes it is
    there).  Calibration noise perturbs the model handed to perception.
    """

    needs_scene_object = True
    chooses_poses = True  # it renders whatever pose it is sent to
    takes_view_frames = True  # k frames of the render, each its own noise (capture.view_frames)
    walls: tuple[str, ...] = ("plain", "stripes")  # what capture.world.wall may be for this renderer

    def __init__(self, capture_cfg, camera: CameraModel, obj: SceneObject | None, noise, seed: int):
        if obj is None:
            raise ConfigError("capture", "the simulated rig needs an object (object=...)")
        self.cfg, self.true_camera, self.truth, self.noise, self.seed = capture_cfg, camera, obj, noise, int(seed)
        self.notes: list[str] = []  # what result.json should say about the scene (the capture stage copies them)
        self.grasp_plane_z_mm = float(capture_cfg.grasp_plane_z_mm)
        self.heights_mm, self._heights_key = view_heights(capture_cfg)
        wall = str((capture_cfg.get("world") or {}).get("wall", "plain"))
        if wall not in self.walls:
            raise ConfigError("capture.world.wall", f"this renderer paints {' or '.join(self.walls)}, got {wall!r}"
                                                    + ("" if "checker" in self.walls else " (checker: capture=mujoco)"))
        self.scene = Scene(obj, wall_stripes=wall == "stripes")
        rng = np.random.default_rng([self.seed, 1])
        # abs: a σ of -0.0 (which the config's checks accept as 0) is "scale < 0" to numpy
        dc = rng.normal(0.0, abs(float(noise.calib_center_px)), 2)
        dxi = rng.normal(0.0, abs(float(noise.calib_xi)))
        self.camera_model = camera.with_changes(cx=camera.cx + dc[0], cy=camera.cy + dc[1], xi=camera.xi + dxi)
        self._check_scene()
        extra = capture_cfg.get("extra") or {}
        self.arm = device_from_config(extra, "arm", Arm, SimArm)
        self.hand = device_from_config(extra, "hand", Hand, SimHand)
        self._check_reach()
        self._check_width()

    def _check_scene(self) -> None:
        path = self.cfg.path
        c = np.asarray(path.center_mm, float)
        dist = np.hypot(*(self.truth.polygon - c).T).max()
        clearance = float(path.radius_mm) - dist
        if clearance < 20.0:
            raise ConfigError(
                "object.pose",
                f"the object reaches {dist:.1f} mm from the camera path's centre but the camera "
                f"circles at capture.path.radius_mm={float(path.radius_mm):g}: it must stay at least "
                f"20 mm inside the camera circle",
            )
        for z in self.heights_mm:
            if not (0.0 < z < self.truth.height_mm):
                raise ConfigError(self._heights_key, f"{z:g} mm must lie between the table and the object's "
                                                     f"top ({self.truth.height_mm:g} mm)")
            self.truth.slice(z)  # a section there (a cone's apex has none): refused here, naming the key


    def _check_reach(self) -> None:
        """The camera circle inside the workspace of an arm that states one (SimArm's reach_mm, min_z_mm,
        max_z_mm): refused before the first view, naming the path's keys, not mid-capture by the arm."""
        reach = getattr(self.arm, "reach_mm", None)
        if reach is None:
            return
        path = self.cfg.path
        off = getattr(self.arm, "camera_offset", None)
        off_mm = float(np.hypot(off.x_mm, off.y_mm)) if off is not None else 0.0
        far = float(np.hypot(*np.asarray(path.center_mm, float))) + float(path.radius_mm) + off_mm
        if far > float(reach):
            raise ConfigError("capture.path.radius_mm",
                              f"the camera circle reaches {far:.0f} mm from the arm's base axis (radius "
                              f"{float(path.radius_mm):g} + |capture.path.center_mm|), beyond the arm's reach of "
                              f"{float(reach):g} mm")
        lo, hi = getattr(self.arm, "min_z_mm", None), getattr(self.arm, "max_z_mm", None)
        for zc in self.heights_mm:
            z = zc - (off.z_mm if off is not None else 0.0)
            if lo is not None and hi is not None and not float(lo) <= z <= float(hi):
                raise ConfigError(self._heights_key, f"puts the hand at {z:g} mm, outside the arm's heights "
                                                     f"[{float(lo):g}, {float(hi):g}] mm")

    def _pixel_mm(self) -> tuple[float, float] | None:
        """(one pixel of the scan curve in mm at the object's far side, that distance in mm), or None.

        A pixel of the grasp plane's image curve spans 360° / (the curve's length in px) of
        bearing; at the distance d of the object's far side from the camera it spans d·Δθ mm.
        """
        with np.errstate(all="ignore"):
            pts = self.true_camera.scan_curve(np.linspace(0.0, 2 * np.pi, 721))
        length_px = float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
        if not np.isfinite(length_px) or length_px <= 0:
            return None
        c = np.asarray(self.cfg.path.center_mm, float)
        dist = float(self.cfg.path.radius_mm) + float(np.hypot(*(self.truth.polygon - c).T).max())
        return dist * 2 * np.pi / length_px, dist

    def _size_key(self) -> str:
        return str((getattr(self.truth, "meta", None) or {}).get("size_key", "object"))

    def _check_width(self) -> None:
        """Refuse an object no view can see: smaller than one pixel of the scan curve across in every
        direction (its largest caliper width, at its far side from the camera: see _pixel_mm)."""
        px = self._pixel_mm()
        if px is None:
            return
        px_mm, dist = px
        size = max_width_mm(self.truth.polygon)
        if size < MIN_SIZE_PX * px_mm:
            raise ConfigError(self._size_key(), f"the object is {size:.3g} mm across at its widest, below what the "
                                                f"views can resolve: a pixel of the scan curve spans {px_mm:.2f} mm "
                                                f"at {dist:.0f} mm from the camera (or bring the camera closer: "
                                                "capture.path.radius_mm)")

    def _note_resolution(self, poses: list[Pose]) -> None:
        """A note when even exact silhouettes from these poses cannot resolve the object.

        A view that sees the object less than one pixel of the scan curve wide gives no silhouette
        to measure; for a sliver (an ellipse 30 x 0.01 mm) those are exactly the views along it,
        the only ones that bound its width, so the hull of the rest is far wider than the object
        however well they are measured (it ended ``ok`` with IoU 0.004 and no word).  The exact-cone
        hull of the planned poses that see the object at least a pixel wide is computed here
        (n wedges, shapely) and a note says so when its IoU against the object is below
        :data:`RESOLVABLE_IOU`.
        """
        from shapely.geometry import Polygon as _P

        poly = _P(self.truth.polygon)
        if not poly.is_valid or poly.area <= 0 or not poses:
            return
        hull_pts = np.asarray(poly.convex_hull.exterior.coords)[:-1]
        far = 1e3 * (float(self.cfg.path.radius_mm) + float(np.hypot(*hull_pts.T).max()))
        px = self._pixel_mm()
        if px is None:
            return
        px_rad = px[0] / px[1]  # one pixel of the scan curve, as a bearing (rad)
        hull, seen = None, 0
        for p in poses:
            c = np.array([p.x_mm, p.y_mm])
            d = hull_pts - c
            if not np.all(np.isfinite(d)) or np.hypot(*d.T).min() <= 0:
                return
            ang = np.arctan2(d[:, 1], d[:, 0])
            mid = np.arctan2(*np.sum(d / np.hypot(*d.T)[:, None], axis=0)[::-1])
            rel = (ang - mid + np.pi) % (2 * np.pi) - np.pi
            lo, hi = mid + rel.min(), mid + rel.max()
            if hi - lo < px_rad:
                continue  # under a pixel wide from here: this view gives no silhouette to measure
            seen += 1
            wedge = _P([tuple(c), tuple(c + far * np.array([np.cos(lo), np.sin(lo)])),
                        tuple(c + far * np.array([np.cos(hi), np.sin(hi)]))])
            hull = wedge if hull is None else hull.intersection(wedge)
        # against the object's convex hull: no silhouette sees into a concavity at any resolution (a concave
        # object's own note says so), so only what the views could resolve is judged here
        ch = poly.convex_hull
        iou = 0.0 if hull is None or hull.is_empty or seen < 3 else \
            float(ch.intersection(hull).area / ch.union(hull).area)
        if iou < RESOLVABLE_IOU:
            thin = min_width_mm(self.truth.polygon)
            self.notes.append(f"{self._size_key()}: the object is {thin:.3g} mm across at its thinnest "
                              f"({thin / px[0]:.2g} px of the scan curve at {px[1]:.0f} mm): {len(poses) - seen} of "
                              f"{len(poses)} views see it less than a pixel wide, and exact silhouettes from the "
                              f"others give a hull with IoU {iou:.3f} against its convex hull: below what the views can resolve "
                              "(a closer camera, capture.path.radius_mm, resolves more)")

    def planned_poses(self, n: int) -> list[Pose]:
        poses = [p for z in self.heights_mm for p in circle_poses(self.cfg.path, n, z)]  # n at each height
        self._note_resolution(poses[:n])  # the footprint's resolution: the same circle at every height
        return poses

    def true_pose(self, view: int, pose: Pose) -> Pose:
        """Where the arm really is when commanded to ``pose`` (seeded per view)."""
        rng = np.random.default_rng([self.seed, 2, view])
        e = rng.normal(0.0, 1.0, 4) * [self.noise.pose_xy_mm, self.noise.pose_xy_mm,
                                        self.noise.pose_z_mm, self.noise.pose_yaw_deg]
        return Pose(pose.x_mm + e[0], pose.y_mm + e[1], pose.z_mm + e[2], pose.yaw_deg + e[3])

    @property
    def renders_box(self) -> bool:
        """It can render a part of the image only (``capture(..., box=)``: the band path of
        softgrasp/stages/band.py), bit-identical there to the whole image: softgrasp's renderer can; a
        rig that overrides :meth:`render` with another (capture=mujoco) has its frames cropped."""
        return type(self).render is SimRig.render

    def capture(self, view: int, pose: Pose, box: tuple[int, int, int, int] | None = None) -> Frame:
        """The view from ``pose`` (noise applied); ``box`` (x0, y0, x1, y1, px): only that part of it,
        every pixel as in the whole view (:attr:`renders_box`).  ``capture.view_frames`` k > 1: k frames
        of the view, each with its own noise, combined by their per-pixel median (as the background's,
        :meth:`background`): a lab's still camera averaging its frames at each pose."""
        self.check_hand_clear(view)
        reached = self.move_arm(view, pose)
        true = self.true_pose(view, reached).as_tuple()
        img = self._rendered(true, box)
        frame = Frame(view, self._frames_of(img, 3, view, box, "view_frames"), reached)
        if bool(self.cfg.get("backgrounds", False)):
            frame.background = self.background(view, true, box)
        return frame

    # ------------------------------------------------------------ rendering ahead
    def prefetch(self, plan: list[tuple[int, Pose]], box: tuple | None = None) -> None:
        """Render the views of ``plan`` ((view, commanded pose), in capture order) ahead, on
        ``capture.render_threads`` threads, while the run takes and perceives the earlier ones.

        Each render is a pure function of the true pose, where the arm puts the camera (the commanded
        pose plus the pose noise, seeded per view): :meth:`capture` takes a render made ahead when its
        view's true pose and box are the ones rendered, so an arm that reports another pose, a retry
        or a view off the plan is rendered then, as without this.  At most threads + 1 renders are in
        flight (whole images: 3.7 MB each).  Only softgrasp's renderer (MuJoCo's context is not shared
        across threads); 1 thread: nothing ahead."""
        self.stop_prefetch()
        threads = self._render_threads(box)
        if threads <= 1 or not self.renders_box or not plan:
            return
        from concurrent.futures import ThreadPoolExecutor

        self._ahead = {"plan": list(plan), "next": 0, "box": box, "futures": {}, "window": threads + 1,
                       "pool": ThreadPoolExecutor(threads, thread_name_prefix="softgrasp-render")}
        self._top_up()

    def _render_threads(self, box: tuple | None) -> int:
        n = int(self.cfg.get("render_threads", 0) or 0)
        if n > 0:
            return n
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
        return 1 if box is not None else min(cores, 4)

    def _top_up(self) -> None:
        a = getattr(self, "_ahead", None)
        while a is not None and len(a["futures"]) < a["window"] and a["next"] < len(a["plan"]):
            view, pose = a["plan"][a["next"]]
            true = self.true_pose(view, pose).as_tuple()
            a["futures"][(true, a["box"])] = (a["next"], a["pool"].submit(self._render_box, true, a["box"]))
            a["next"] += 1

    def _render_box(self, true: tuple, box: tuple | None) -> np.ndarray:
        return self.render(true) if box is None else self.render(true, box=self._grown(box))

    def _rendered(self, true: tuple, box: tuple | None) -> np.ndarray:
        """The noise-free render of ``true`` (over ``box`` grown by the blur's reach): made ahead, or now."""
        a = getattr(self, "_ahead", None)
        got = None if a is None else a["futures"].pop((true, box), None)
        if got is not None:  # the renders planned before this one were not asked for (a view taken off the
            for key in [k for k, (i, _) in a["futures"].items() if i < got[0]]:  # plan): let them go
                a["futures"].pop(key)[1].cancel()
        try:
            return self._render_box(true, box) if got is None else got[1].result()
        finally:
            self._top_up()

    def stop_prefetch(self) -> None:
        """Drop the renders made ahead (the threads finish the one each is on)."""
        a, self._ahead = getattr(self, "_ahead", None), None
        if a is not None:
            a["pool"].shutdown(wait=True, cancel_futures=True)

    def disconnect(self) -> None:
        self.stop_prefetch()
        super().disconnect()

    def _grown(self, box: tuple | None) -> tuple | None:
        """``box`` grown by what the image noise's blur reads, inside the image."""
        if box is None:
            return None
        r = blur_reach_px(self.noise)
        W, H = self.true_camera.width, self.true_camera.height
        x0, y0, x1, y1 = box
        return max(x0 - r, 0), max(y0 - r, 0), min(x1 + r, W), min(y1 + r, H)

    def _noisy(self, img: np.ndarray, rng: np.random.Generator, box: tuple | None) -> np.ndarray:
        whole = (self.true_camera.height, self.true_camera.width)
        return apply_image_noise(img, self.noise, rng, box, whole)

    def background(self, view: int, true_pose: tuple, box: tuple | None = None) -> np.ndarray:
        """The empty scene (no object) from the same true pose, with its own image noise (seeded per
        view, independent of the view's): the pass a lab records before placing the object.

        ``capture.background_frames`` k > 1: k frames, each with its own noise, combined by their
        per-pixel median (rounded to 8 bits), as a lab takes a few frames at each pose of its
        background pass: the pass's noise falls by about 1/sqrt(k) (the median of k is ~0.7-0.8 as
        efficient as their mean) and, from 3 frames on, a salt or pepper pixel of one frame is voted out.  Frame 0 is
        drawn as the single frame is, so k = 1 is the background it always was.
        The render is cached per pose (a retried view does not render it twice); the noise is not.
        """
        key = (tuple(float(t) for t in true_pose), bool(self.cfg.supersample), box)
        cache = self.__dict__.setdefault("_bg_cache", {})
        if key not in cache:
            cache.clear()  # one pose at a time: the views of a run are all different
            cache[key] = (self.render(true_pose, empty=True) if box is None else
                          self.render(true_pose, empty=True, box=self._grown(box)))
        return self._frames_of(cache[key], 4, view, box, "background_frames")

    def _frames_of(self, img: np.ndarray, stream: int, view: int, box: tuple | None, key: str) -> np.ndarray:
        """``capture.<key>`` frames of the noise-free render ``img``, each with its own image noise (frame i
        of the view seeded [seed, stream, view, i], frame 0 [seed, stream, view]: one frame is the frame it
        always was), combined by their per-pixel median (:func:`median_frame`)."""
        k = int(self.cfg.get(key, 1))
        frames = [self._noisy(img, np.random.default_rng([self.seed, stream, view] + ([i] if i else [])), box)
                  for i in range(k)]
        return median_frame(frames)

    def render(self, true_pose: tuple, empty: bool = False, box: tuple | None = None) -> np.ndarray:
        """The noise-free view (H, W, 3) float32 BGR 0..255 from ``true_pose`` (x, y, z mm, yaw deg);
        ``empty``: without the object; ``box`` (x0, y0, x1, y1): that part only.  A rig with another
        renderer overrides this (and is then handed whole views: :attr:`renders_box`)."""
        scene = self.empty_scene if empty else self.scene
        return render_view(self.true_camera, scene, true_pose, supersample=bool(self.cfg.supersample),
                           band_rays=str(self.cfg.get("band_rays", "edges")), box=box,
                           room_cache=True if self._poses_repeat else "again")

    @property
    def _poses_repeat(self) -> bool:
        """No pose noise: every run of a sweep takes the same true poses, whose rooms the renderer caches at
        their first view (under pose noise, from their second)."""
        if "_repeat" not in self.__dict__:
            self._repeat = not any(float(getattr(self.noise, k, 0.0) or 0.0)
                                   for k in ("pose_xy_mm", "pose_z_mm", "pose_yaw_deg"))
        return self._repeat

    @property
    def empty_scene(self) -> Scene:
        """The scene with the object taken away (a prism with no pieces: every ray misses it)."""
        if "_empty_scene" not in self.__dict__:
            self._empty_scene = empty_scene(self.scene)
        return self._empty_scene
