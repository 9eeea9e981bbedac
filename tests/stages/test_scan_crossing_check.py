"""The scan refuses a view whose silhouette ends at the scan circle instead of crossing it.

Known answers: annular red sectors drawn about the image centre (tests/stages/test_scan_circle.py's
``sector_image``); the scan curve of the paper's camera is the circle of radius fx/ξ about the centre.
Which side is "up" (the world's, elevation > 0) comes from projecting a ray raised by 5° (DESIGN §2: the
camera frame is the hand's flipped about x, z down), not from the code under test."""

import numpy as np
import pytest

from softgrasp.errors import StageError

from .test_scan_circle import CAM, run_scan, sector_image

R = CAM.scan_radius_px()


def _radius_of(elevation_deg: float) -> float:
    th = np.deg2rad(30.0)
    hand = np.array([np.sin(th), np.cos(th), np.tan(np.deg2rad(elevation_deg))])
    p = CAM.project((hand @ np.diag([1.0, -1.0, -1.0]))[None])[0]
    return float(np.hypot(p[0] - CAM.cx, p[1] - CAM.cy))


UP_IS_OUT = _radius_of(5.0) > _radius_of(0.0)


def test_a_sector_crossing_the_circle_is_scanned():
    r = run_scan(sector_image([(20.0, 60.0)]))
    assert np.rad2deg(r.theta_s) == pytest.approx(20.0, abs=0.05)


def _sector(a: float, side: str, past_px: float) -> np.ndarray:
    """A 40° sector from bearing ``a`` that ends ``past_px`` beyond the scan circle towards ``side`` (the
    world's up for "top"), and reaches far across it the other way."""
    outward = UP_IS_OUT == (side == "top")
    return sector_image([(a, a + 40.0)], r_in=40.0 if outward else R - past_px,
                        r_out=R + past_px if outward else 110.0)


@pytest.mark.parametrize("side", ["top", "foot"])
@pytest.mark.parametrize("a", [0.0, 95.0, 200.0, 310.0])
def test_a_sector_ending_at_the_circle_is_refused_naming_the_grasp_plane(side, a):
    with pytest.raises(StageError) as e:  # its rim on the circle (0.1-0.2 px short of it, the rim breaks into pieces of arc)
        run_scan(_sector(a, side, 0.0))
    msg = str(e.value)
    assert "ends at the scan circle instead of crossing it" in msg and f"at its {side} edge" in msg
    assert "capture.grasp_plane_z_mm" in msg and ("lower" if side == "top" else "higher") in msg
    assert e.value.view == 7


@pytest.mark.parametrize("side", ["top", "foot"])
@pytest.mark.parametrize("a", [0.0, 95.0, 200.0, 310.0])
def test_a_sector_reaching_a_pixel_past_the_circle_is_scanned(side, a):
    assert np.rad2deg(run_scan(_sector(a, side, 1.0)).theta_e) % 360 == pytest.approx((a + 40.0) % 360, abs=0.1)


@pytest.mark.slow
def test_a_grasp_plane_at_the_prisms_top_fails_in_one_line(tmp_path):
    """The rectangular prism is 138 mm tall: at 137.9 mm the run had ended ok with a hull of a third of the
    slice's area (IoU 0.35 against the exact-cone hull); now every view is refused and the run says why."""
    import json

    from softgrasp.pipeline import run_pipeline

    from ..conftest import compose_cfg

    with pytest.raises(StageError):
        run_pipeline(compose_cfg(["capture.grasp_plane_z_mm=137.9", "n=12", "execute=dryrun",
                                  "recording.enabled=false", "recording.plots=false"]), tmp_path, progress=False)
    r = json.loads((tmp_path / "result.json").read_text())
    msg = r["error"]["message"]
    assert r["status"] == "failed" and "\n" not in msg
    assert "ends at the scan circle instead of crossing it" in msg and "in 12 of 12 views" in msg
    assert "capture.grasp_plane_z_mm" in msg


def test_holes_in_the_mask_on_the_circle_are_not_a_top():
    """A 2 x 3 px hole of the wall's colour on the curve near each end and at the middle (a printed label, a
    highlight): the check reads only where the curve's own sample is the object's and asks two probes of
    three at an end, so the sector is scanned, not refused as ending at the circle."""
    img = sector_image([(20.0, 60.0)])
    for t in np.deg2rad([21.0, 40.0, 59.0]):
        x, y = CAM.scan_curve(np.array([t]))[0]
        img[int(y) - 1:int(y) + 2, int(x) - 1:int(x) + 1] = (150, 155, 140)  # the background colour BG
    s = run_scan(img)
    assert np.rad2deg(s.theta_e) == pytest.approx(60.0, abs=0.5)


def test_a_top_at_one_end_of_the_arc_only_is_refused():
    """The step block's base under its post, as seen from a camera at the base's top: one end of the arc is
    the post (it crosses the circle), the other the base's top (it ends there)."""
    post = sector_image([(20.0, 45.0)])  # reaches far across the circle both ways
    base = _sector(40.0, "top", 0.0)  # from 40° to 80°: its top on the circle
    # (0.1-0.2 px short of it the base's rim on the curve breaks into pieces of arc, the post's is chosen and
    # measured: a limit of the check, docs/method.md)
    img = np.where((post != sector_image([])).any(axis=2, keepdims=True), post, base)
    with pytest.raises(StageError, match="ends at the scan circle instead of crossing it"):
        run_scan(img)


@pytest.mark.parametrize("tilt", [(0.0, 0.0, 0.0), (5.0, 3.0, 0.0), (-4.0, 0.0, 30.0)])
def test_the_probes_lie_half_a_pixel_off_the_curve_towards_the_worlds_up_and_down(tilt):
    """For a level and two tilted mounts: each probe is 0.5 px from its scan-curve point, and its pixel
    lifted back to a ray (CameraModel.lift, the inverse of the projection the probes were made with) points
    above the grasp plane for "top" and below it for "foot" (the hand frame's z, DESIGN §2)."""
    from softgrasp.camera.model import FLIP, CameraModel
    from softgrasp.stages.scan.circle import _crossing_probes, scan_curve_samples

    cam = CameraModel(tilt_rpy_deg=tilt)
    n = 512
    _, p0, _ = scan_curve_samples(cam, n)
    probes, _ = _crossing_probes(cam, n)
    to_hand = (FLIP @ cam.tilt).T  # a camera-frame row vector times this is the hand frame's
    for side, sign in ((0, 1.0), (1, -1.0)):
        ok = np.isfinite(probes[side]).all(axis=1)
        assert ok.mean() > 0.99
        assert np.allclose(np.linalg.norm(probes[side][ok] - p0[ok], axis=1), 0.5, atol=1e-9)
        elevation = np.rad2deg(np.arcsin((cam.lift(probes[side][ok]) @ to_hand)[:, 2]))
        assert (sign * elevation > 0.05).all()  # half a pixel is ~0.4° of elevation on this camera
