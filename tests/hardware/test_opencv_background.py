"""capture=opencv's background pass (capture.extra.background; softgrasp/hardware/opencv_camera.py):
one image of a fixed camera's empty scene, a recorded pass along the same poses, or a live pass the
arm walks before the object is placed.  The object is blue, which segment=redness cannot see, so the
hulls here come from segment=background alone; the references are the exact-cone hulls of the true
object from the true poses (softgrasp.stages.evaluate), independent of the segmentation."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from shapely.geometry import Polygon

from softgrasp.errors import ConfigError, InputError, StageError
from softgrasp.hardware.opencv_camera import OpenCVRig, turntable_pose
from softgrasp.hardware.sim.render import Scene, empty_scene, render_view
from softgrasp.hardware.sim.rig import circle_poses
from softgrasp.objects import build_object
from softgrasp.pipeline import build_camera, run_pipeline
from softgrasp.stages.evaluate import exact_cone_hull

from ..conftest import compose_cfg
from . import fake_lab_driver
from .test_opencv_camera import turntable_frames

N = 8
BLUE = "object.color_bgr=[200,80,40]"
OBJ = ["object=tri_prism", "object.pose.x_mm=13", "object.pose.y_mm=-8", "object.pose.yaw_deg=17", BLUE]


def _u8(img: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def _iou(a, b) -> float:
    a, b = Polygon(a), Polygon(b)
    return a.intersection(b).area / a.union(b).area


def _write_frames(folder, frames) -> str:
    """Lossless frames as an image sequence (what a lab's grabber or ``ffmpeg -i v.avi %03d.png`` gives)."""
    folder.mkdir(parents=True, exist_ok=True)
    for k, f in enumerate(frames):
        assert cv2.imwrite(str(folder / f"{k:03d}.png"), f)
    return str(folder / "%03d.png")


@pytest.fixture(scope="module")
def circle_renders():
    """The blue prism and the empty scene from the arm's N poses (noise-free renders, float BGR)."""
    base = compose_cfg(OBJ)
    cam = build_camera(base)
    poses = circle_poses(base.capture.path, N, 69.0)
    scene = Scene(build_object(base.object))
    views = [render_view(cam, scene, p.as_tuple(), supersample=True) for p in poses]
    empties = [render_view(cam, empty_scene(scene), p.as_tuple(), supersample=True) for p in poses]
    return base, poses, views, empties


class StagedLiveRig(OpenCVRig):
    """capture=opencv on a live camera (a stand-in for cv2.VideoCapture) that sees, from wherever the
    arm is, the empty scene until :meth:`place_object` and the object after, each read with its own
    σ = 2 levels of pixel noise."""

    renders: dict = {}  # (x, y) of a pose, rounded to 0.1 mm -> (empty, with the object): float BGR
    instances: list["StagedLiveRig"] = []

    def __init__(self, capture_cfg, camera, obj=None, noise=None, seed=0):
        self.placed_after: int | None = None  # the arm's moves when the object was placed
        self.cleared_after: int | None = None  # ... and when the table was cleared
        self.reads = 0
        self.grabs = 0  # frames dropped (capture.extra.flush_frames) before reads
        self.fail_reads = set(capture_cfg.extra.get("fail_reads", []))  # reads that give no frame
        self.rng = np.random.default_rng(7)
        super().__init__(capture_cfg, camera, obj, noise, seed, capture_factory=self._open)
        self.object_there = self.background_mode != "pass"  # without a live pass the object is already placed
        StagedLiveRig.instances.append(self)

    def _open(self, src, api):
        """The live device 0 is the stand-in; a recorded background is opened by OpenCV."""
        return _LiveStandIn(self) if src == 0 else cv2.VideoCapture(src, api)

    def clear_table(self) -> None:
        assert self.cleared_after is None, "the table is cleared once, before the pass"
        self.cleared_after = len(self.arm.moves)

    def place_object(self) -> None:
        self.placed_after = len(self.arm.moves)
        self.object_there = True

    def frame(self) -> np.ndarray:
        p = self.arm.current_pose()
        empty, full = self.renders[(round(p.x_mm, 1), round(p.y_mm, 1))]
        clean = full if self.object_there else empty
        return _u8(clean + self.rng.normal(0.0, 2.0, clean.shape))


class _LiveStandIn:
    def __init__(self, rig: StagedLiveRig):
        self.rig = rig

    def isOpened(self) -> bool:  # noqa: N802 - cv2.VideoCapture's names
        return True

    def set(self, *a) -> bool:
        return True

    def get(self, *a) -> float:
        return 0.0

    def grab(self) -> bool:
        self.rig.grabs += 1
        return True

    def read(self):
        self.rig.reads += 1
        if self.rig.reads in self.rig.fail_reads:
            return False, None
        return True, self.rig.frame()

    def release(self) -> None:
        pass


def _live(*extra):
    return compose_cfg([*OBJ, "capture=opencv", "capture.extra.source=0",
                        "capture._target_=tests.hardware.test_opencv_background.StagedLiveRig",
                        "capture.extra.arm._target_=tests.hardware.fake_lab_driver.LabArm",
                        "+capture.extra.arm.resolution_mm=0.001", "capture.extra.flush_frames=0",
                        "segment=background", f"n={N}", "execute=dryrun", *extra])


@pytest.mark.slow
def test_a_live_pass_before_the_object_is_placed(circle_renders, tmp_path, monkeypatch):
    """background=pass: the table cleared, the arm walks the N poses with the empty scene (3 frames
    each, their median), the object is placed, then the views are taken; every view gets its own
    pose's empty scene."""
    base, poses, views, empties = circle_renders
    StagedLiveRig.renders = {(round(p.x_mm, 1), round(p.y_mm, 1)): (e, v) for p, v, e in zip(poses, views, empties)}
    StagedLiveRig.instances.clear()
    fake_lab_driver.LabArm.instances.clear()
    cfg = _live("capture.extra.background=pass", "capture.background_frames=3")
    res = run_pipeline(cfg, tmp_path, progress=False)
    rig, arm = StagedLiveRig.instances[-1], fake_lab_driver.LabArm.instances[-1]
    assert res["status"] == "ok"
    assert rig.cleared_after == 0 and rig.placed_after == N  # cleared, the pass, the object placed, the views
    assert len(arm.moves) == 2 * N
    assert [(round(p.x_mm, 3), round(p.y_mm, 3)) for p in arm.moves[:N]] == \
        [(round(p.x_mm, 3), round(p.y_mm, 3)) for p in poses]
    # each pose's background is the median of its 3 noisy frames: σ ≈ 2·0.67 (a median of 3 of normal noise)
    for v, e in enumerate(empties):
        lit = (e > 10) & (e < 245)  # not the black beyond the lens's circle, where the noise is clipped
        d = rig._bg_pass[v].astype(float)[lit] - e[lit]
        assert 1.0 < d.std() < 1.6 and abs(d.mean()) < 0.05
    exact = exact_cone_hull(build_object(base.object), np.array([[p.x_mm, p.y_mm] for p in poses]))
    assert _iou(res["hull"]["vertices_mm"], exact.vertices) >= 0.99  # measured 0.9965
    assert res["edges"]["n_real"] == 3


@pytest.mark.slow
def test_a_camera_fault_in_the_live_pass_is_retried_and_the_pass_resumes(circle_renders, tmp_path):
    """Reads 3-4 (the pass's poses 2 and 3 at 1 frame each) give no frame: the view that started the
    pass is retried (capture.retries=2), the pass resumes at pose 3 and every view keeps its own
    pose's background; no view is skipped."""
    base, poses, views, empties = circle_renders
    StagedLiveRig.renders = {(round(p.x_mm, 1), round(p.y_mm, 1)): (e, v) for p, v, e in zip(poses, views, empties)}
    StagedLiveRig.instances.clear()
    res = run_pipeline(_live("capture.extra.background=pass", "+capture.extra.fail_reads=[3,4]"), tmp_path,
                       progress=False)
    rig = StagedLiveRig.instances[-1]
    assert res["status"] == "ok" and all(v["status"] == "used" for v in res["views"])
    assert rig.placed_after is not None and sorted(rig._bg_pass) == list(range(N))
    assert rig.reads == 2 * N + 2  # the pass's N frames and the views' N, and the two that failed
    for v, e in enumerate(empties):
        lit = (e > 10) & (e < 245)
        assert np.abs(rig._bg_pass[v].astype(float)[lit] - e[lit]).mean() < 2.5  # σ 2 of its own pose's scene


@pytest.mark.slow
def test_a_live_camera_reads_its_poses_frames_of_a_recorded_pass(circle_renders, tmp_path):
    """A live camera with the pass recorded earlier: view k reads the pass's frame
    frame_start + k·frame_step (here 2 + k: two frames lead the sequence)."""
    base, poses, views, empties = circle_renders
    StagedLiveRig.renders = {(round(p.x_mm, 1), round(p.y_mm, 1)): (e, v) for p, v, e in zip(poses, views, empties)}
    lead = [np.zeros((480, 640, 3), np.uint8)] * 2
    bg = _write_frames(tmp_path / "empty", lead + [_u8(e) for e in empties])
    StagedLiveRig.instances.clear()
    rig_cfg = _live(f"capture.extra.background={bg}", "capture.extra.frame_start=2")
    res = run_pipeline(rig_cfg, tmp_path / "run", progress=False)
    rig = StagedLiveRig.instances[-1]
    assert res["status"] == "ok" and rig.placed_after is None  # nothing to wait for
    exact = exact_cone_hull(build_object(base.object), np.array([[p.x_mm, p.y_mm] for p in poses]))
    assert _iou(res["hull"]["vertices_mm"], exact.vertices) >= 0.99
    # the same pass without its two lead frames ends at frame 7: view 7 would read frame 9
    short = _write_frames(tmp_path / "short", [_u8(e) for e in empties])
    with pytest.raises(ConfigError, match=r"has 8 frames, but the views read frames up to 9"):
        run_pipeline(_live(f"capture.extra.background={short}", "capture.extra.frame_start=2"), tmp_path / "r2",
                     progress=False)


@pytest.mark.slow
def test_a_recorded_pass_along_the_same_poses(circle_renders, tmp_path):
    """background=empty/%03d.png: the empty scene recorded along the arm's circle, read at each view's
    frame; the views themselves from another sequence."""
    base, poses, views, empties = circle_renders
    src = _write_frames(tmp_path / "views", [_u8(v) for v in views])
    bg = _write_frames(tmp_path / "empty", [_u8(e) for e in empties])
    cfg = compose_cfg([*OBJ, "capture=opencv", f"capture.extra.source={src}",
                       "capture.extra.arm._target_=tests.hardware.fake_lab_driver.LabArm",
                       "+capture.extra.arm.resolution_mm=0.001", f"capture.extra.background={bg}",
                       "segment=background", f"n={N}", "execute=dryrun"])
    res = run_pipeline(cfg, tmp_path / "run", progress=False)
    assert res["status"] == "ok"
    exact = exact_cone_hull(build_object(base.object), np.array([[p.x_mm, p.y_mm] for p in poses]))
    assert _iou(res["hull"]["vertices_mm"], exact.vertices) >= 0.99
    # recorded, the dataset carries each view's background and replays to the same hull
    from softgrasp.io.dataset import read_dataset
    from softgrasp.tools.record import main as record
    over = [*OBJ, "capture=opencv", f"capture.extra.source={src}",
            "capture.extra.arm._target_=tests.hardware.fake_lab_driver.LabArm", "+capture.extra.arm.resolution_mm=0.001",
            f"capture.extra.background={bg}", f"n={N}"]
    assert record([*over, f"out={tmp_path / 'ds'}"]) == 0
    ds = read_dataset(tmp_path / "ds")
    assert all(np.array_equal(ds.load_background(i), _u8(e)) for i, e in enumerate(empties))
    again = run_pipeline(compose_cfg([*OBJ, "capture=replay", f"capture.dataset={tmp_path / 'ds'}",
                                      "segment=background", "execute=dryrun"]), tmp_path / "replay", progress=False)
    assert again["hull"]["vertices_mm"] == pytest.approx(res["hull"]["vertices_mm"], abs=1e-9)
    # the same views without their backgrounds: segment=background says what it needs
    cfg.capture.extra.background = None
    with pytest.raises(StageError, match="no background .* in 8 of 8 views: .* capture.extra.background for "
                                         "capture=opencv"):
        run_pipeline(cfg, tmp_path / "run2", progress=False)


@pytest.mark.slow
def test_one_image_is_a_turntables_background(tmp_path):
    """The object turns, the camera stays: one image of the empty turntable is every view's background."""
    base = compose_cfg(OBJ)
    cam = build_camera(base)
    frames, fixed = turntable_frames(base, N)
    empty = _u8(render_view(cam, empty_scene(Scene(build_object(base.object))), fixed.as_tuple(), supersample=True))
    assert cv2.imwrite(str(tmp_path / "empty.png"), empty)
    src = _write_frames(tmp_path / "turn", frames)
    cfg = compose_cfg([*OBJ, "capture=opencv", f"capture.extra.source={src}", "capture.extra.poses=turntable",
                       f"capture.extra.background={tmp_path / 'empty.png'}", "segment=background", f"n={N}",
                       "execute=dryrun"])
    res = run_pipeline(cfg, tmp_path / "run", progress=False)
    assert res["status"] == "ok"
    poses = np.array([turntable_pose(fixed, (0.0, 0.0), k * 360.0 / N).as_tuple()[:2] for k in range(N)])
    exact = exact_cone_hull(build_object(base.object), poses)
    assert _iou(res["hull"]["vertices_mm"], exact.vertices) >= 0.99


def _rig(tmp_path, *overrides) -> OpenCVRig:
    cfg = compose_cfg(["capture=opencv", *overrides])
    return OpenCVRig(cfg.capture, build_camera(cfg))


def test_background_sources_are_checked(tmp_path, monkeypatch):
    img = tmp_path / "empty.png"
    assert cv2.imwrite(str(img), np.zeros((480, 640, 3), np.uint8))
    small = tmp_path / "small.png"
    assert cv2.imwrite(str(small), np.zeros((240, 320, 3), np.uint8))
    video = _write_frames(tmp_path / "v", [np.zeros((480, 640, 3), np.uint8)])
    arm = ["capture.extra.arm._target_=tests.hardware.fake_lab_driver.LabArm"]
    tt = ["capture.extra.poses=turntable", f"capture.extra.source={video}"]
    with pytest.raises(ConfigError, match="capture.extra.background': one image .* fixed camera"):
        _rig(tmp_path, "capture.extra.source=0", *arm, f"capture.extra.background={img}")
    with pytest.raises(ConfigError, match="capture.extra.background': pass walks the arm's poses"):
        _rig(tmp_path, *tt, "capture.extra.background=pass")
    with pytest.raises(ConfigError, match="pass takes frames from a live camera"):
        _rig(tmp_path, f"capture.extra.source={video}", *arm, "capture.extra.background=pass")
    with pytest.raises(ConfigError, match="capture.extra.background': no such file"):
        _rig(tmp_path, *tt, f"capture.extra.background={tmp_path / 'nope.png'}")
    with pytest.raises(ConfigError, match="is a folder: give an image sequence pattern"):
        _rig(tmp_path, *tt, f"capture.extra.background={tmp_path / 'v'}")
    # an image is what OpenCV reads as one, whatever its suffix or a '%' in its path
    odd = tmp_path / "100%" / "empty.ppm"
    odd.parent.mkdir()
    assert cv2.imwrite(str(odd), np.zeros((480, 640, 3), np.uint8))
    assert _rig(tmp_path, *tt, f"capture.extra.background={odd}").background_mode == "image"
    with pytest.raises(ConfigError, match="one image .* fixed camera"):
        _rig(tmp_path, "capture.extra.source=0", *arm, f"capture.extra.background={odd}")
    with pytest.raises(ConfigError, match="is a live source"):
        _rig(tmp_path, *tt, "capture.extra.background=1")
    with pytest.raises(ConfigError, match="capture.background_frames': is 4, but a recorded background"):
        _rig(tmp_path, *tt, f"capture.extra.background={video}", "capture.background_frames=4")
    with pytest.raises(InputError, match="small.png: is 320x240, the camera model says 640x480"):
        _rig(tmp_path, *tt, f"capture.extra.background={small}")
    small_seq = _write_frames(tmp_path / "s", [np.zeros((240, 320, 3), np.uint8)])
    rig = _rig(tmp_path, *tt, f"capture.extra.background={small_seq}")
    with pytest.raises(ConfigError, match="capture.extra.background': .*320x240, the camera model says 640x480"):
        rig.connect()  # the recorded pass is checked once, not view by view
    assert not rig.camera.is_connected and not rig._bg_camera.is_connected
    assert _rig(tmp_path, *tt, f"capture.extra.background={img}").background_mode == "image"
    # a live pass waits for Enter: without a terminal it says so at connect, before the arm connects
    monkeypatch.setattr("sys.stdin", None)
    fake_lab_driver.LabArm.instances.clear()
    rig = _rig(tmp_path, "capture.extra.source=0", *arm, "capture.extra.background=pass")
    with pytest.raises(ConfigError, match="stdin is not a terminal: record the empty scene first"):
        rig.connect()
    assert not fake_lab_driver.LabArm.instances[-1].is_connected


def test_end_of_input_at_the_passs_prompt_is_one_line(monkeypatch):
    def eof(prompt):
        raise EOFError
    monkeypatch.setattr("builtins.input", eof)
    with pytest.raises(StageError, match="end of input.* nothing with the object was captured"):
        OpenCVRig._ask("place the object")


# ------------------------------------------------------------ the simulators
def test_the_simulators_background_pass_takes_the_median_of_its_frames():
    """capture.background_frames=k: k frames of the empty scene, each with its own noise, combined by
    their median; k = 1 is the single noisy frame it always was (frame 0 is drawn the same way)."""
    from softgrasp.hardware.sim.rig import SimRig

    def rig(k: int) -> SimRig:
        cfg = compose_cfg([*OBJ, "noise=paper", f"capture.background_frames={k}"])
        return SimRig(cfg.capture, build_camera(cfg), build_object(cfg.object), cfg.noise, 0)

    one, five = rig(1), rig(5)
    pose = (0.0, -200.0, 69.0, 0.0)
    clean = one.render(pose, empty=True)
    clean = cv2.GaussianBlur(clean, (0, 0), float(one.noise.blur_sigma_px))  # what the noise presets blur first
    lit = (clean > 10) & (clean < 245)
    b1, b5 = one.background(3, pose), five.background(3, pose)
    assert b1.dtype == b5.dtype == np.uint8
    first = five._noisy(five.render(pose, empty=True), np.random.default_rng([0, 4, 3]), None)
    assert np.array_equal(b1, first)  # k = 1: frame 0 alone, drawn as before
    e1, e5 = b1[lit] - clean[lit], b5[lit] - clean[lit]
    # a median of 5 normal draws has ~0.54 the variance of one (efficiency 0.74 of the mean's 0.2)
    # salt and pepper (noise=paper) is voted out of the median, so only the single frame's tail is heavy
    assert np.median(np.abs(e5)) < 0.8 * np.median(np.abs(e1))
    assert np.abs(e5).max() < 40 < np.abs(e1).max()


def test_the_simulators_views_take_the_median_of_their_frames():
    """capture.view_frames=k: k frames of the view, each with its own noise, combined by their median;
    k = 1 is the frame it always was; the band's box of the median is the whole median's part."""
    from softgrasp.hardware.base import Pose
    from softgrasp.hardware.sim.rig import SimRig
    from softgrasp.stages.band import band_crop

    def rig(k: int) -> SimRig:
        cfg = compose_cfg([*OBJ, "noise=paper", f"capture.view_frames={k}"])
        return SimRig(cfg.capture, build_camera(cfg), build_object(cfg.object), cfg.noise, 0)

    one, five, cropped = rig(1), rig(5), rig(5)
    pose = Pose(0.0, -200.0, 69.0, 90.0)
    cfg = compose_cfg([*OBJ, "noise=paper", "capture.view_frames=5"])
    x0, y0, x1, y1 = box = band_crop(build_camera(cfg), cfg.scan, cfg.segment).box
    with one, five, cropped:
        f1, f5, part = one.capture(3, pose), five.capture(3, pose), cropped.capture(3, pose, box=box)
    true = one.true_pose(3, f1.pose).as_tuple()
    clean = cv2.GaussianBlur(one.render(true), (0, 0), float(one.noise.blur_sigma_px))
    first = one._noisy(one.render(true), np.random.default_rng([0, 3, 3]), None)
    assert np.array_equal(f1.image, first)  # k = 1: the single frame, drawn as before
    lit = (clean > 10) & (clean < 245)
    e1, e5 = f1.image[lit] - clean[lit], f5.image[lit] - clean[lit]
    assert np.median(np.abs(e5)) < 0.8 * np.median(np.abs(e1))  # a median of 5: ~0.54 the variance of one
    assert np.abs(e5).max() < 40 < np.abs(e1).max()  # salt and pepper voted out
    assert np.array_equal(part.image, f5.image[y0:y1, x0:x1])


def test_a_live_camera_takes_the_median_of_its_frames_at_each_view(circle_renders, tmp_path):
    """capture=opencv, capture.view_frames=3 on a live camera: three fresh frames at each view, their
    median (σ ≈ 2·0.67), the buffer flushed before the first of them only (the camera stands still);
    on a recorded source (one frame per view) the option is refused at once."""
    base, poses, views, empties = circle_renders
    StagedLiveRig.renders = {(round(p.x_mm, 1), round(p.y_mm, 1)): (e, v) for p, v, e in zip(poses, views, empties)}
    cfg = _live("capture.view_frames=3", "capture.extra.flush_frames=2")
    rig = StagedLiveRig(cfg.capture, build_camera(cfg))
    with rig:
        planned = rig.planned_poses(N)
        frames = [rig.capture(v, p) for v, p in enumerate(planned[:3])]
    assert rig.reads == 9 and rig.grabs == 3 * 2
    for f, clean in zip(frames, views):
        lit = (clean > 10) & (clean < 245)
        d = f.image.astype(float)[lit] - clean[lit]
        assert 1.0 < d.std() < 1.6 and abs(d.mean()) < 0.1  # one frame: σ ≈ 2
    video = _write_frames(tmp_path / "v", [_u8(views[0])])
    with pytest.raises(ConfigError, match="capture.view_frames': is 3, but capture.extra.source .* is a recording"):
        _rig(tmp_path, "capture.extra.poses=turntable", f"capture.extra.source={video}", "capture.view_frames=3")


@pytest.mark.parametrize("key", ["view_frames", "background_frames"])
@pytest.mark.parametrize("bad", ["0", "65", "-1"])  # (a non-integer is refused by the schema at composition)
def test_frame_counts_are_whole_numbers_from_1_to_64(key, bad):
    from softgrasp.config import validate

    with pytest.raises(ConfigError, match=f"capture.{key}': must be a whole number in \\[1, 64\\]"):
        validate(compose_cfg([f"capture.{key}={bad}"]))


def test_background_frames_where_no_pass_is_taken_is_said(tmp_path):
    """capture.background_frames > 1 with no background pass, or on a replay (which reads the pass its
    dataset recorded), does nothing: the run says so instead of ignoring it silently."""
    red = [o for o in OBJ if o != BLUE]
    sim = run_pipeline(compose_cfg([*red, "n=4", "execute=dryrun", "recording=off", "capture.background_frames=3"]),
                       tmp_path / "sim", progress=False)
    assert any("capture.background_frames=3 has no effect: no background pass was taken" in n for n in sim["notes"])
    ds = Path(__file__).resolve().parents[2] / "datasets" / "tri_prism_paper"
    rep = run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={ds}", "execute=dryrun", "recording=off",
                                    "capture.background_frames=3"]), tmp_path / "rep", progress=False)
    assert any("has no effect on a replay" in n for n in rep["notes"])
    rep = run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={ds}", "execute=dryrun", "recording=off",
                                    "capture.view_frames=2"]), tmp_path / "rep2", progress=False)
    assert any("capture.view_frames=2 has no effect on a replay" in n for n in rep["notes"])
    taken = run_pipeline(compose_cfg([*OBJ, "n=4", "execute=dryrun", "recording=off", "capture.backgrounds=true",
                                      "capture.background_frames=3", "segment=background"]), tmp_path / "bg",
                         progress=False)
    assert not any("background_frames" in n for n in taken["notes"])
