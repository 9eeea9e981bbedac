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
    with pytest.raises(StageError) as e:  # its rim 0.2 px short of the circle: the rim's pixels on it are partly covered
        run_scan(_sector(a, side, -0.2))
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
