"""capture=opencv: frames through cv2.VideoCapture from a video file written here (MJPG in .avi,
frames rendered by the simulator), poses from an arm driver or a turntable's angles."""

from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from omegaconf import OmegaConf
from shapely.geometry import Polygon

from softgrasp.io.dataset import read_dataset
from softgrasp.errors import ConfigError
from softgrasp.hardware.base import BadFrameError, DeviceNotConnectedError, DeviceTimeoutError, Pose
from softgrasp.hardware.opencv_camera import OpenCVCamera, OpenCVRig, parse_source, turntable_pose
from softgrasp.hardware.replay import truth_object
from softgrasp.hardware.sim.render import Scene, render_view
from softgrasp.hardware.sim.rig import circle_poses
from softgrasp.objects import build_object
from softgrasp.pipeline import build_camera, run_pipeline
from softgrasp.stages.evaluate import exact_cone_hull

from ..conftest import compose_cfg
from . import fake_lab_driver
from .fault_backends import HangingOpenCVRig

DATASETS = Path(__file__).resolve().parents[2] / "datasets"
W, H = 640, 480


def write_video(path: Path, frames) -> Path:
    fourcc = cv2.VideoWriter_fourcc(*"MJPG")
    w = cv2.VideoWriter(str(path), fourcc, 10.0, (W, H))
    assert w.isOpened(), "this OpenCV build cannot write MJPG .avi"
    w.set(cv2.VIDEOWRITER_PROP_QUALITY, 100)
    for f in frames:
        w.write(f)
    w.release()
    return path


def iou(a, b) -> float:
    a, b = Polygon(a), Polygon(b)
    return a.intersection(b).area / a.union(b).area


@pytest.fixture(scope="module")
def rect_video(tmp_path_factory):
    """The 8 rendered views of datasets/rect_prism_paper as an MJPG video (an arm's circle)."""
    ds = read_dataset(DATASETS / "rect_prism_paper")
    return write_video(tmp_path_factory.mktemp("video") / "rect.avi", [ds.load_image(i) for i in range(len(ds))]), ds


# --------------------------------------------------------------- the camera
@pytest.mark.slow
def test_camera_reads_frames_by_index_and_refuses_bad_ones(rect_video):
    video, ds = rect_video
    cam = OpenCVCamera(parse_source(str(video)), W, H, timeout_ms=2000)
    with pytest.raises(DeviceNotConnectedError):
        cam.read()
    with cam:
        assert cam.frame_count == 8
        f3 = cam.read(frame_index=3)
        f0 = cam.read(frame_index=0)  # seeks back
        f1 = cam.read()
        assert f3.shape == (H, W, 3) and f3.dtype == np.uint8
        for f, i in ((f3, 3), (f0, 0), (f1, 1)):  # MJPG at quality 100: a few levels off
            assert np.abs(f.astype(int) - ds.load_image(i)).mean() < 2.5
        with pytest.raises(BadFrameError, match="no frame 8, the video has 8"):
            cam.read(frame_index=8)
    assert not cam.is_connected
    with OpenCVCamera(str(video), 320, 240) as small:
        with pytest.raises(BadFrameError, match="frame is 640x480, the camera model says 320x240"):
            small.read()


def test_sources():
    assert parse_source(0) == 0 and parse_source("2") == 2
    assert parse_source("rtsp://10.0.0.5/stream") == "rtsp://10.0.0.5/stream"
    assert parse_source("frames/%03d.png") == "frames/%03d.png"
    with pytest.raises(ConfigError, match="capture.extra.source': no such video file 'nope.avi'"):
        parse_source("nope.avi")
    with pytest.raises(ConfigError, match="needs a source"):
        parse_source(None)
    with pytest.raises(BadFrameError, match="cannot open"):
        OpenCVCamera(99, W, H).connect()  # no such device


class _LiveStandIn:
    """A live camera at its boundary: numbered frames; read number ``hang_at`` hangs ``hang_s``."""

    def __init__(self, hang_at=None, hang_s=0.0, bad_at=None):
        self.n, self.hang_at, self.hang_s, self.bad_at = 0, hang_at, hang_s, bad_at
        self.released = False
        self.unblock = threading.Event()

    def isOpened(self):
        return True

    def set(self, prop, value):
        return True

    def get(self, prop):
        return 0.0

    def grab(self):
        return True

    def read(self):
        k, self.n = self.n, self.n + 1
        if k == self.hang_at:
            self.unblock.wait(self.hang_s)
        if k == self.bad_at:
            return True, np.zeros((H, W), np.float32)
        return True, np.full((H, W, 3), k, np.uint8)

    def release(self):
        self.released = True


def test_a_hung_read_times_out_and_its_stale_frame_is_dropped():
    dev = _LiveStandIn(hang_at=1, hang_s=0.3)
    cam = OpenCVCamera(0, W, H, timeout_ms=100, capture_factory=lambda s, a: dev)
    with cam:
        assert cam.read()[0, 0, 0] == 0
        t0 = time.perf_counter()
        with pytest.raises(DeviceTimeoutError, match="no frame within 100 ms"):
            cam.read()
        assert time.perf_counter() - t0 < 0.25
        # the hung read (frame 1) returns while we wait: live, so it is stale and dropped
        assert cam.read(timeout_ms=1000)[0, 0, 0] == 2
    assert dev.released


def test_a_read_still_hung_is_waited_for_again_and_a_bad_frame_refused():
    dev = _LiveStandIn(hang_at=0, hang_s=10.0, bad_at=1)
    with OpenCVCamera(0, W, H, timeout_ms=50, capture_factory=lambda s, a: dev) as cam:
        with pytest.raises(DeviceTimeoutError):
            cam.read()
        with pytest.raises(DeviceTimeoutError, match="an earlier read is still hung"):
            cam.read()
        dev.unblock.set()
        with pytest.raises(BadFrameError, match="frame is float32, need 8-bit"):
            cam.read(timeout_ms=1000)
        assert cam.read()[0, 0, 0] == 2


# ------------------------------------------------------------------ arm mode
@pytest.mark.slow
def test_opencv_with_a_lab_arm_driver(rect_video, tmp_path):
    """capture=opencv, frames from the video, poses from the lab's arm (picked up by _target_)."""
    video, ds = rect_video
    fake_lab_driver.LabArm.instances.clear()
    cfg = compose_cfg(["capture=opencv", f"capture.extra.source={video}",
                       "capture.extra.arm._target_=tests.hardware.fake_lab_driver.LabArm",
                       "+capture.extra.arm.resolution_mm=0.001", f"camera.file={DATASETS / 'rect_prism_paper'}/dataset.yaml",
                       "n=8", "execute=dryrun"])
    res = run_pipeline(cfg, tmp_path, progress=False)
    assert res["status"] == "ok" and res["metrics"] == {}  # a real camera knows no truth
    arm = fake_lab_driver.LabArm.instances[-1]
    assert len(arm.moves) == 8 and not arm.is_connected and not arm.retreated
    assert [round(v["x_mm"], 6) for v in res["views"]] == [round(p.x_mm, 6) for p in arm.moves]
    truth = truth_object(ds)
    exact = exact_cone_hull(truth, np.array([v.true_pose[:2] for v in ds.views]))
    # replayed losslessly this dataset gives 0.768 / 0.992 vs exact cones; MJPG costs a little
    assert iou(res["hull"]["vertices_mm"], truth.polygon) >= 0.75
    assert iou(res["hull"]["vertices_mm"], exact.vertices) >= 0.97
    assert res["edges"]["n_real"] == 4


@pytest.mark.slow
def test_nbv_moves_a_lab_arm_to_the_poses_it_chooses(rect_video, tmp_path):
    """capture.policy=nbv with an arm: the arm goes where nbv asks, in its order; the video's frame
    of each is the frame of that pose (the recorded circle), so the hull is the one those views give."""
    video, ds = rect_video
    fake_lab_driver.LabArm.instances.clear()
    cfg = compose_cfg(["capture=opencv", f"capture.extra.source={video}",
                       "capture.extra.arm._target_=tests.hardware.fake_lab_driver.LabArm",
                       "+capture.extra.arm.resolution_mm=0.001", f"camera.file={DATASETS / 'rect_prism_paper'}/dataset.yaml",
                       "n=8", "execute=dryrun", "capture.policy=nbv", "capture.max_views=6"])
    res = run_pipeline(cfg, tmp_path, progress=False)
    nb = res["nbv"]
    assert res["status"] == "ok" and 4 <= nb["views_taken"] <= 6 and nb["order"][:4] == [0, 2, 4, 6]
    arm = fake_lab_driver.LabArm.instances[-1]
    planned = circle_poses(cfg.capture.path, 8, float(cfg.capture.grasp_plane_z_mm))
    assert [(round(p.x_mm, 3), round(p.y_mm, 3)) for p in arm.moves] == \
        [(round(planned[i].x_mm, 3), round(planned[i].y_mm, 3)) for i in nb["order"]]
    truth = truth_object(ds)
    exact = exact_cone_hull(truth, np.array([ds.views[i].true_pose[:2] for i in nb["order"]]))
    assert iou(res["hull"]["vertices_mm"], exact.vertices) >= 0.97


@pytest.mark.slow
def test_nbv_on_a_turntable_is_refused_naming_the_policy(rect_video, tmp_path):
    cfg = compose_cfg(["capture=opencv", f"capture.extra.source={rect_video[0]}", "capture.extra.poses=turntable",
                       "n=8", "execute=dryrun", "capture.policy=nbv"])
    with pytest.raises(ConfigError, match=r"capture\.policy': nbv takes the views in an order it chooses: OpenCVRig"):
        run_pipeline(cfg, tmp_path, progress=False)


@pytest.mark.slow
def test_arm_mode_needs_an_arm(rect_video):
    cfg = compose_cfg(["capture=opencv", f"capture.extra.source={rect_video[0]}"])
    with pytest.raises(ConfigError, match=r"capture\.extra\.arm': poses=arm needs the arm's driver"):
        OpenCVRig(cfg.capture, build_camera(cfg))
    cfg = compose_cfg(["capture=opencv", f"capture.extra.source={rect_video[0]}", "capture.extra.poses=gantry"])
    with pytest.raises(ConfigError, match="capture.extra.poses"):
        OpenCVRig(cfg.capture, build_camera(cfg))


@pytest.mark.slow
def test_a_timeout_recovered_on_retry_and_a_frame_beyond_the_video_skipped(rect_video, tmp_path, caplog):
    video, ds = rect_video
    HangingOpenCVRig.instances.clear()
    # frame 2 hangs 0.3 s: attempt 1 (0-0.2 s) and 2 (0.2-0.4 s, waiting for the same read) ...
    # ... attempt 2 gets it; frame_step 1 from frame 1: view 7 asks for frame 8, past the end
    cfg = compose_cfg(["capture=opencv", "capture._target_=tests.hardware.fault_backends.HangingOpenCVRig",
                       f"capture.extra.source={video}", "capture.extra.arm._target_=softgrasp.hardware.sim.arm.SimArm",
                       "capture.timeout_ms=200", "capture.retries=2", "capture.extra.frame_start=1",
                       "+capture.extra.hang_frames=[3]", "+capture.extra.hang_s=0.3",
                       f"camera.file={DATASETS / 'rect_prism_paper'}/dataset.yaml", "n=8", "execute=dryrun"])
    with caplog.at_level("WARNING", logger="softgrasp.stages.capture"):
        res = run_pipeline(cfg, tmp_path, progress=False)
    warned = [r.getMessage() for r in caplog.records if r.name == "softgrasp.stages.capture"]
    assert any(m.startswith("view 2 attempt 1:") and "no frame within 200 ms" in m for m in warned)
    assert not any(m.startswith("view 2 attempt 2") for m in warned)
    st = {v["view"]: (v["status"], v["error"]) for v in res["views"]}
    assert res["status"] == "ok"
    assert st[2][0] == "used"  # frame 3 came on the second attempt
    assert st[7] == ("skipped", "camera '%s': no frame 8, the video has 8" % video)
    assert json.loads((tmp_path / "result.json").read_text())["views"][7]["status"] == "skipped"


# ----------------------------------------------------------------- turntable
def test_turntable_pose_mapping():
    cam = Pose(0.0, -200.0, 69.0, 0.0)
    # a quarter turn CCW of the object = the camera a quarter turn CW about the axis
    assert turntable_pose(cam, (0.0, 0.0), 90.0).as_tuple() == pytest.approx((-200.0, 0.0, 69.0, -90.0), abs=1e-9)
    # about an off-centre axis, the distance to the axis is kept and the camera keeps facing it
    p = turntable_pose(Pose(10.0, -190.0, 69.0, 0.0), (10.0, 10.0), 30.0)
    assert math.hypot(p.x_mm - 10.0, p.y_mm - 10.0) == pytest.approx(200.0)
    fwd = (-math.sin(math.radians(p.yaw_deg)), math.cos(math.radians(p.yaw_deg)))  # image-up in the world
    to_axis = ((10.0 - p.x_mm) / 200.0, (10.0 - p.y_mm) / 200.0)
    assert fwd == pytest.approx(to_axis)


@pytest.mark.slow
def test_turntable_angles_from_a_log_a_list_or_steps(tmp_path, rect_video):
    video = rect_video[0]
    log = tmp_path / "angles.csv"
    log.write_text("frame,angle_deg\n" + "".join(f"{2 * k},{45.0 * k}\n" for k in range(8)))
    base = ["capture=opencv", f"capture.extra.source={video}", "capture.extra.poses=turntable"]

    def rig(*ov):
        cfg = compose_cfg([*base, *ov])
        return OpenCVRig(cfg.capture, build_camera(cfg))

    r = rig(f"capture.extra.turntable.angles_file={log}")
    assert r.turntable_angles(4) == ([0.0, 90.0, 180.0, 270.0], [0, 4, 8, 12])
    r = rig("capture.extra.turntable.angles_deg=[0,120,240]", "capture.extra.turntable.direction=cw")
    assert r.turntable_angles(3) == ([-0.0, -120.0, -240.0], [0, 1, 2])
    with pytest.raises(ConfigError, match="angles for only 3 frames"):
        r.turntable_angles(4)
    r = rig("capture.extra.frame_step=3")
    assert r.turntable_angles(4) == ([0.0, 90.0, 180.0, 270.0], [0, 3, 6, 9])
    poses = r.planned_poses(4)
    assert [round(p.yaw_deg, 9) for p in poses] == [0.0, -90.0, -180.0, 90.0]  # in [-180, 180) as circle_poses


def turntable_frames(base, n: int) -> tuple[list[np.ndarray], object]:
    """n frames of ``base``'s object (at x 13, y -8 mm, yaw 17°) turned about the turntable axis by
    360/n each, seen from one fixed camera on the path (the room does not turn); and that camera."""
    cam = build_camera(base)
    fixed = circle_poses(base.capture.path, 1, 69.0)[0]  # (0, -200), facing the axis
    frames = []
    for k in range(n):
        phi = math.radians(k * 360.0 / n)
        oc = OmegaConf.to_container(base.object, resolve=True)
        oc["pose"] = {"x_mm": math.cos(phi) * 13 + math.sin(phi) * 8, "y_mm": math.sin(phi) * 13 - math.cos(phi) * 8,
                      "yaw_deg": 17 + k * 360.0 / n}
        img = render_view(cam, Scene(build_object(OmegaConf.create(oc))), fixed.as_tuple(), supersample=True)
        frames.append(np.clip(np.rint(img), 0, 255).astype(np.uint8))
    return frames, fixed


@pytest.mark.slow
def test_turntable_video_gives_the_hull(tmp_path):
    """The object turns, the camera stays: frames rendered with the object rotated about the
    turntable axis, seen from one fixed camera (the room does not turn)."""
    n = 8
    base = compose_cfg(["object=tri_prism", "object.pose.x_mm=13", "object.pose.y_mm=-8", "object.pose.yaw_deg=17"])
    frames, fixed = turntable_frames(base, n)
    video = write_video(tmp_path / "turn.avi", frames)
    cfg = compose_cfg(["capture=opencv", f"capture.extra.source={video}", "capture.extra.poses=turntable",
                       f"n={n}", "execute=dryrun"])
    res = run_pipeline(cfg, tmp_path / "run", progress=False)
    assert res["status"] == "ok"
    truth = build_object(base.object)  # the object at turntable angle 0: the run's world frame
    poses = np.array([turntable_pose(fixed, (0.0, 0.0), k * 360.0 / n).as_tuple()[:2] for k in range(n)])
    exact = exact_cone_hull(truth, poses)
    hull = res["hull"]["vertices_mm"]
    print("turntable IoU vs truth %.3f, vs exact cones %.3f" % (iou(hull, truth.polygon), iou(hull, exact.vertices)))
    # the same 8 poses in simulation (lossless, noise=none): 0.686 vs truth, 0.997 vs the exact cones
    assert iou(exact.vertices, truth.polygon) == pytest.approx(0.688, abs=0.002)
    assert iou(hull, truth.polygon) >= 0.67
    assert iou(hull, exact.vertices) >= 0.97
