import cv2
import numpy as np
import pytest

from softgrasp.camera.model import CameraModel, camera_to_world


@pytest.fixture
def distorted():
    return CameraModel(fx=300, fy=310, cx=320, cy=240, skew=0.5, dist=(-0.1, 0.03, 0.001, -0.002), xi=0.9)


def test_project_matches_cv2_omnidir(distorted):
    rng = np.random.default_rng(0)
    X = rng.normal(size=(500, 3))
    X[:, 2] = np.abs(X[:, 2]) + 0.1
    ours = distorted.project(X)
    ref, _ = cv2.omnidir.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), distorted.K,
                                       distorted.xi, distorted.D)
    np.testing.assert_allclose(ours, ref.reshape(-1, 2), atol=1e-9)


def test_lift_inverts_project(distorted):
    rng = np.random.default_rng(1)
    X = rng.normal(size=(500, 3))
    X[:, 2] = np.abs(X[:, 2]) + 0.2
    X /= np.linalg.norm(X, axis=1, keepdims=True)
    np.testing.assert_allclose(distorted.lift(distorted.project(X)), X, atol=1e-10)


def test_scan_curve_is_the_papers_circle():
    cam = CameraModel()  # fx = 66.5, xi = 0.95 -> r = 70 px
    th = np.deg2rad([0.0, 90.0, 180.0, 270.0, 33.0])
    p = cam.scan_curve(th)
    expect = np.stack([cam.cx + 70 * np.sin(th), cam.cy - 70 * np.cos(th)], axis=1)
    np.testing.assert_allclose(p, expect, atol=1e-9)
    assert cam.scan_radius_px() == pytest.approx(70.0)


def test_scan_angle_is_a_compass_bearing_at_yaw_zero():
    cam = CameraModel()
    # east (θ = 90°) images to the right of the centre; lifted and rotated it is world +x
    ray = cam.lift(cam.scan_curve(np.deg2rad([90.0])))[0]
    world = camera_to_world(0.0) @ ray
    np.testing.assert_allclose(world, [1.0, 0.0, 0.0], atol=1e-12)
    # at yaw 90° (hand turned to face west) image-up is west
    world = camera_to_world(np.pi / 2) @ cam.lift(cam.scan_curve(np.array([0.0])))[0]
    np.testing.assert_allclose(world, [-1.0, 0.0, 0.0], atol=1e-12)


def test_tilted_mount_bends_the_scan_curve():
    cam = CameraModel(tilt_rpy_deg=(3.0, 0.0, 0.0))
    r = np.hypot(*(cam.scan_curve(np.linspace(0, 2 * np.pi, 72)) - [cam.cx, cam.cy]).T)
    assert np.ptp(r) > 1.0  # no longer a circle about the centre


@pytest.mark.parametrize("bad", [dict(fx=0), dict(xi=float("nan")), dict(dist=(0, 0, 0))])
def test_validate_names_the_key(bad):
    with pytest.raises(ValueError, match=r"camera\.(fx|xi|D)"):
        CameraModel().with_changes(**bad).validate()
