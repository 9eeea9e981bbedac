"""Calibration: real parabolic-mirror images (Mei's toolbox), rendered boards, the camera file, the CLI.

Timing (2 cores): chessboard detection is the slow part (~0.35 s per 1280x1024
image), so the real images are detected once per session (module fixtures) and
both fits reuse the detections.
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from softgrasp.camera.calibration import (
    FIX_FLAGS, calibrate_detections, calibrate_images, detect_corners, flags_from_fix, list_images,
)
from softgrasp.camera.files import read_camera_file, write_camera_file
from softgrasp.tools.calibrate import main
from softgrasp.camera.model import CameraModel
from softgrasp.errors import InputError
from softgrasp.camera.refine import refine
from softgrasp.hardware.sim.chessboard import (
    board_points, board_pose_facing, nrooks_offsets, render_chessboard,
)

MEI = Path(__file__).resolve().parents[1] / "datasets" / "mei-parabolic-calib"
BOARD, SQUARE = (8, 6), 42.0


# ----------------------------------------------------------------- real data
@pytest.fixture(scope="module")
def mei_detections():
    return [detect_corners(p, BOARD) for p in list_images(MEI)]


@pytest.fixture(scope="module")
def mei_cal(mei_detections):
    return calibrate_detections(mei_detections, BOARD, SQUARE)  # defaults: skew fixed, mirror=catadioptric


@pytest.fixture(scope="module")
def mei_free(mei_detections):
    return calibrate_detections(mei_detections, BOARD, SQUARE, mirror="free")


@pytest.fixture(scope="module")
def mei_xi1(mei_detections):
    return calibrate_detections(mei_detections, BOARD, SQUARE, mirror="parabolic")


def test_mei_images_shipped():
    files = list_images(MEI)
    assert [f.name for f in files] == [f"img_para_{i:03d}.png" for i in range(1, 11)]
    assert (MEI / "SOURCE.md").is_file()


@pytest.mark.slow
def test_mei_board_found_in_every_image(mei_detections):
    assert all(d.corners is not None and d.corners.shape == (48, 2) for d in mei_detections)
    assert all(d.image_size == (1280, 1024) for d in mei_detections)


@pytest.mark.slow
def test_mei_calibration_rms_below_half_pixel_on_all_ten_views(mei_cal):
    r = mei_cal
    assert r.rms_px < 0.5
    # cv2.omnidir's own initialisation drops the two boards nearest the image centre;
    # the joint refinement puts them back with poses from the start camera's rays.
    assert {Path(p).name for p in set(r.images) - set(r.cv2_used)} == {"img_para_003.png", "img_para_006.png"}
    assert r.used == r.images and r.rejected == []
    assert set(r.per_image_rms_px) == set(r.used)
    assert all(0.15 < e < 0.5 for e in r.per_image_rms_px.values())
    # The RMS is the RMS over all corners of the per-image figures (48 corners each).
    assert r.rms_px == pytest.approx(np.sqrt(np.mean([e**2 for e in r.per_image_rms_px.values()])), rel=1e-9)
    cam = r.camera
    assert (cam.width, cam.height) == (1280, 1024)
    assert abs(cam.cx - 643.0) < 2 and abs(cam.cy - 521.0) < 2  # the mirror's centre in the image
    assert abs(cam.fx / cam.fy - 1) < 2e-3


@pytest.mark.slow
def test_mei_xi_is_one(mei_cal, mei_free, mei_xi1):
    """The parabolic mirror's ξ = 1, three ways.

    Measured (OpenCV 5.1 corners): the images' own optimum over the model's whole
    range is ξ = 1.021; the default bound of a catadioptric mirror (ξ ≤ 1) is then
    active and the fit sits on ξ = 1; ξ held at 1 (mirror=parabolic) gives the same
    camera.  The profile of the fit shows how loosely the images pin ξ down with k1,
    k2 free (0.92–1.34 at 95 %): cv2.omnidir alone stopped at ξ = 1.27 (8 views) in
    a shallow side minimum 0.00006 px above the optimum.
    """
    assert mei_cal.mirror == "catadioptric" and mei_cal.xi_bounds == (0.0, 1.0)
    assert mei_cal.camera.xi == 1.0 and mei_cal.xi_at_bound
    assert abs(mei_free.camera.xi - 1.0) < 0.05 and not mei_free.xi_at_bound
    assert mei_xi1.camera.xi == 1.0
    a, b = mei_xi1.camera, mei_cal.camera  # the same optimum, reached from different starts
    assert np.allclose(a.K, b.K, atol=1e-5) and np.allclose(a.D, b.D, atol=1e-8)
    assert mei_free.rms_px <= mei_cal.rms_px + 1e-9 and mei_cal.rms_px - mei_free.rms_px < 1e-3
    for r in (mei_cal, mei_free, mei_xi1):
        sup = r.xi_support
        assert sup.lo < 1.0 < sup.hi and not (sup.lo_open or sup.hi_open)
        assert 0.85 < sup.lo and sup.hi < 1.45
        assert abs(sup.best_xi - mei_free.camera.xi) < 0.01


@pytest.mark.slow
def test_mei_cv2_start_is_kept_on_record(mei_cal):
    assert mei_cal.cv2_rms_px < 0.5
    assert len(mei_cal.cv2_used) == 8


def _with_corners(d, corners):
    return type(d)(d.path, d.image_size, corners, d.method, d.reason)


@pytest.mark.slow
def test_a_misdetected_board_is_dropped_after_the_joint_fit(mei_detections, mei_cal):
    """Two corners swapped in one view (a detector mislabel): that view alone is dropped,
    with its RMS in the reason, and the others fit as before."""
    dets = list(mei_detections)
    c = dets[4].corners.copy()
    c[[5, 30]] = c[[30, 5]]
    dets[4] = _with_corners(dets[4], c)
    r = calibrate_detections(dets, BOARD, SQUARE)
    assert [Path(x.path).name for x in r.rejected] == ["img_para_005.png"]
    assert "more than 4x the median" in r.rejected[0].reason and "misdetected" in r.rejected[0].reason
    assert len(r.used) == 9 and r.rms_px < 0.5
    assert abs(r.camera.fx - mei_cal.camera.fx) < 3


@pytest.mark.slow
def test_a_board_no_pose_fits_is_rejected_with_the_reason(mei_detections):
    """Corners scattered at random: cv2.omnidir's initialisation drops the view, no pose
    fits it either, and the reason says both."""
    dets = list(mei_detections)
    rng = np.random.default_rng(0)
    dets[2] = _with_corners(dets[2], rng.uniform([300, 200], [1000, 800], size=(48, 2)))
    r = calibrate_detections(dets, BOARD, SQUARE)
    assert [Path(x.path).name for x in r.rejected] == ["img_para_003.png"]
    assert "no board pose fits it" in r.rejected[0].reason
    assert len(r.used) == 9 and r.rms_px < 0.5


@pytest.mark.slow
def test_mei_pixel_to_ray_mapping_is_the_same_along_the_valley(mei_detections, mei_cal):
    """What the pipeline uses is the mapping: the fit held at ξ = 1.3 (near the far end
    of the supported range; focal length and k1 move with it) maps pixels to the same
    rays within half a pixel over the annulus the boards cover, and puts the horizon
    (the scan circle) at the same radius."""
    r = mei_cal
    obj = board_points(BOARD, SQUARE)
    corners = {d.path: d.corners for d in mei_detections}
    far = refine(r.camera.with_changes(xi=1.3), obj, [corners[p] for p in r.used], r.rvecs, r.tvecs,
                 ("skew",), (1.3, 1.3))
    a, b = r.camera, far.camera
    assert b.xi == 1.3 and abs(b.fx - a.fx) > 30  # really somewhere else along the valley
    assert far.rms_px - r.rms_px < 0.002
    th = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    worst = 0.0
    for rad in (100, 150, 200, 250, 300, 340):  # the annulus the boards cover, px
        px = np.stack([a.cx + rad * np.cos(th), a.cy + rad * np.sin(th)], axis=-1)
        worst = max(worst, float(np.max(np.linalg.norm(b.project(a.lift(px)) - px, axis=1))))
    assert worst < 0.5
    assert abs(a.scan_radius_px() - b.scan_radius_px()) < 0.3


@pytest.mark.slow
def test_per_image_errors_are_recomputed_from_the_poses(mei_cal):
    r = mei_cal
    obj = board_points(BOARD, SQUARE).reshape(1, -1, 3)
    assert len(r.used) == len(r.rvecs) == len(r.tvecs)
    p = r.used[0]
    corners = detect_corners(p, BOARD).corners
    proj, _ = cv2.omnidir.projectPoints(obj, r.rvecs[0].reshape(3, 1), r.tvecs[0].reshape(3, 1),
                                        r.camera.K, r.camera.xi, r.camera.D.reshape(1, 4))
    e = np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - corners) ** 2, axis=1)))
    assert e == pytest.approx(r.per_image_rms_px[p], rel=1e-9)


# -------------------------------------------------------------- camera file
@pytest.mark.slow
def test_camera_file_round_trip(tmp_path, mei_cal):
    out = write_camera_file(tmp_path / "camera.yaml", mei_cal)
    cam = read_camera_file(out)
    assert cam == mei_cal.camera
    doc = yaml.safe_load(out.read_text())
    assert doc["camera"] == mei_cal.camera.to_dict()  # exactly a dataset.yaml camera block
    cal = doc["calibration"]
    assert cal["rms_px"] == pytest.approx(mei_cal.rms_px)
    assert cal["board"] == [8, 6] and cal["square_mm"] == 42.0
    assert len(cal["source_images"]) == 10
    assert set(cal["per_image_rms_px"]) == {Path(p).name for p in mei_cal.used}
    assert {x["image"] for x in cal["rejected"]} == {Path(x.path).name for x in mei_cal.rejected}
    assert all(x["reason"] for x in cal["rejected"])
    assert not list(tmp_path.glob(".*tmp"))  # the atomic write left no temp file


@pytest.mark.parametrize("text, needle, line", [
    ("camera: [1, 2]\n", "no 'camera:' block", None),
    ("camera:\n  model: mei\n  image_size: [640, 480]\n  K: [[1, 0], [0, 1]]\n  D: [0, 0, 0, 0]\n  xi: 1\n",
     "camera.K", 4),
    ("camera:\n  model: mei\n  image_size: [640, 480]\n  K: [[100, 0, 320], [0, 100, 240], [0, 0, 1]]\n"
     "  D: [0, 0, 0, 0]\n", "missing key 'xi'", 1),
    ("camera:\n  model: mei\n  image_size: [640, 480]\n  K: [[100, 0, 320], [0, 100, 240], [0, 0, 1]]\n"
     "  D: [0, 0, 0, 0]\n  xi: .nan\n", "camera.xi", 6),
    ("camera:\n  model: [unclosed\n", "not valid YAML", None),
    # found in review: these gave Python's own message and the line of the block
    ("camera:\n  model: mei\n  image_size: [640]\n  K: [[100, 0, 320], [0, 100, 240], [0, 0, 1]]\n"
     "  D: [0, 0, 0, 0]\n  xi: 1\n", "camera.image_size: need [width, height]", 3),
    ("camera:\n  model: mei\n  image_size: [640, 480]\n  K: [[100, 0, 320], [0, 100, 240], [0, 0, 1]]\n"
     "  D: [0.1, abc, 0, 0]\n  xi: 1\n", "camera.D: need 4 numbers", 5),
    ("camera:\n  model: mei\n  image_size: [640, 480]\n  K: [[100, 0, 320], [0, 100, 240], [0, 0, 1]]\n"
     "  D: [0, 0, 0, 0]\n  xi: one\n", "camera.xi: need a number", 6),
])
def test_read_camera_file_refuses_bad_content(tmp_path, text, needle, line):
    p = tmp_path / "cam.yaml"
    p.write_text(text)
    with pytest.raises(InputError) as ei:
        read_camera_file(p)
    assert needle in str(ei.value) and str(p) in str(ei.value)
    if line is not None:
        assert ei.value.line == line


def test_read_camera_file_missing(tmp_path):
    with pytest.raises(InputError, match="no such camera file"):
        read_camera_file(tmp_path / "nope.yaml")


def test_read_camera_file_reads_a_dataset_yaml_camera_block(tmp_path):
    cam = CameraModel(fx=80.0, fy=80.5, cx=321.0, cy=238.0, xi=0.9, dist=(0.01, 0.0, 0.0, 0.0))
    p = tmp_path / "dataset.yaml"
    p.write_text(yaml.safe_dump({"format": "softgrasp-dataset/1", "camera": cam.to_dict(), "grasp_plane_z_mm": 69.0}))
    assert read_camera_file(p) == cam


# ---------------------------------------------------------------- simulator
def test_nrooks_offsets_are_staggered():
    o = nrooks_offsets(4)
    assert o.shape == (16, 2)
    assert len(set(np.round(o[:, 0] * 16, 6))) == 16 and len(set(np.round(o[:, 1] * 16, 6))) == 16
    assert np.allclose(o.mean(axis=0), 0) and np.all(np.abs(o) < 0.5)
    strata = {(int((x + 0.5) * 4), int((y + 0.5) * 4)) for x, y in o}
    assert len(strata) == 16


def test_render_puts_corners_where_the_model_projects_them():
    cam = CameraModel(fx=100.0, fy=100.0)
    rv, tv = board_pose_facing(30, -10, 450, BOARD, SQUARE, (10, -10), 5)
    img = render_chessboard(cam, BOARD, SQUARE, rv, tv)
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8
    assert np.all(img[..., 0] == img[..., 2])  # grey, BGR
    assert img[240, 320, 0] == 0  # the camera's own blob at the centre
    proj, _ = cv2.omnidir.projectPoints(board_points(BOARD, SQUARE).reshape(1, -1, 3), rv.reshape(3, 1),
                                        tv.reshape(3, 1), cam.K, cam.xi, cam.D.reshape(1, 4))
    proj = proj.reshape(-1, 2)
    # Next to a corner the squares alternate: the four diagonal neighbours at 2 px
    # are dark, light, dark, light.
    g = img[..., 0].astype(float)
    u, v = proj[9]
    q = [g[int(round(v + dy)), int(round(u + dx))] for dx, dy in ((2, 2), (-2, 2), (-2, -2), (2, -2))]
    assert abs(q[0] - q[2]) < 60 and abs(q[1] - q[3]) < 60 and abs(q[0] - q[1]) > 100


def _sim_views(cam: CameraModel, folder: Path, scale: float, noise: float = 2.0) -> list[Path]:
    """Ten boards around the camera, 0.35-0.6 m (× scale) away, tilted up to 25°."""
    poses = [(0, -10, 450, (0, 0), 0), (36, 5, 500, (20, 0), 10), (72, -25, 400, (0, 25), -10),
             (108, -5, 600, (-20, 10), 5), (144, 10, 450, (15, -15), 0), (180, -35, 380, (10, 0), 20),
             (216, 0, 550, (0, -20), -15), (252, -15, 420, (-25, 0), 0), (288, 10, 520, (0, 15), 10),
             (324, -45, 350, (20, 20), 0)]
    rng = np.random.default_rng(7)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for k, (az, el, d, tilt, roll) in enumerate(poses):
        rv, tv = board_pose_facing(az, el, d * scale, BOARD, SQUARE, tilt, roll)
        p = folder / f"board_{k:02d}.png"
        cv2.imwrite(str(p), render_chessboard(cam, BOARD, SQUARE, rv, tv, noise_sigma=noise, rng=rng))
        paths.append(p)
    return paths


# Tolerances: on these renders (16 staggered rays a pixel, σ = 2 grey levels of
# noise) cornerSubPix places corners to 0.05-0.08 px RMS, with a bias of a few
# hundredths of a pixel from the curvature of the squares' edges (it assumes
# straight edges through the corner).  Measured recovery errors over fx = 66.5, 100
# and 150 px, with and without noise: ξ ≤ 0.001, fx, fy ≤ 0.08 px (0.1 %), cx, cy
# ≤ 0.17 px.  The tolerances are about twice that: ξ 0.003, focal 0.25 %, centre
# 0.3 px.  For the pipeline, 0.3 px of centre error on the r = 70 px scan circle
# is at most 0.25° of bearing; the calibration test is the guard against a
# systematic error, the calibration's own noise is far below it.
@pytest.mark.parametrize("fx, scale, min_views", [(100.0, 1.0, 10), (66.5, 0.7, 7)],
                         ids=["fx100", "default-fx66.5"])
@pytest.mark.slow
def test_calibration_recovers_the_rendering_camera(tmp_path, fx, scale, min_views):
    truth = CameraModel(fx=fx, fy=fx)  # the default camera, focal length aside
    paths = _sim_views(truth, tmp_path, scale)
    # The simulator's camera has no lens distortion: calibrate that model.
    r = calibrate_images(paths, BOARD, SQUARE, flags=flags_from_fix(("skew", "k1", "k2", "p1", "p2")))
    c = r.camera
    assert r.fixed == ("skew", "k1", "k2", "p1", "p2")
    assert len(r.used) >= min_views
    assert r.rms_px < 0.15
    assert abs(c.xi - truth.xi) < 0.003
    assert abs(c.fx / truth.fx - 1) < 2.5e-3 and abs(c.fy / truth.fy - 1) < 2.5e-3
    assert abs(c.cx - truth.cx) < 0.3 and abs(c.cy - truth.cy) < 0.3
    assert c.dist == (0.0, 0.0, 0.0, 0.0)
    # What the pipeline takes from it: the scan curve (docs/method.md.3), derived from the
    # calibrated model, lies on the simulator's own within 0.3 px (measured 0.13 and 0.18 px).
    th = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    assert np.max(np.linalg.norm(c.scan_curve(th) - truth.scan_curve(th), axis=1)) < 0.3


@pytest.mark.slow
def test_full_model_fits_as_well_but_xi_slides_along_the_valley(tmp_path):
    """With k1, k2 free (the default), renders of a distortion-free camera are fitted
    as well as by the exact model, with ξ and fx off along the (ξ, γ, k1) valley
    (measured: ξ 0.931 for 0.95, fx 98.97 for 100).  What the pipeline needs is kept:
    the centre, and the horizon's radius (the scan circle, docs/method.md.3)."""
    truth = CameraModel(fx=100.0, fy=100.0)
    paths = _sim_views(truth, tmp_path, 1.0)
    free = calibrate_images(paths, BOARD, SQUARE)  # default: only the skew fixed
    exact = calibrate_images(paths, BOARD, SQUARE, fixed=("skew", "k1", "k2", "p1", "p2"))
    assert free.rms_px < 0.1
    assert free.rms_px - exact.rms_px < 0.003
    c = free.camera
    assert abs(c.xi - truth.xi) < 0.1 and abs(c.fx / truth.fx - 1) < 0.05
    assert abs(c.cx - truth.cx) < 0.3 and abs(c.cy - truth.cy) < 0.3
    assert abs(c.scan_radius_px() - truth.scan_radius_px()) < 0.2
    # ... and the fit's profile along ξ says so: the true ξ is inside the supported range
    # (measured 0.89-1.05), while the exact model pins it to 0.949-0.950.
    assert free.xi_support.lo < truth.xi < free.xi_support.hi
    assert exact.xi_support.lo < truth.xi < exact.xi_support.hi
    assert exact.xi_support.hi - exact.xi_support.lo < 0.02


# ------------------------------------------------------------------ the CLI
@pytest.mark.slow
def test_cli_calibrates_the_mei_images(tmp_path, capsys):
    out = tmp_path / "camera.yaml"
    rc = main([str(MEI), "board=8x6", "square_mm=42", f"out={out}"])
    text = capsys.readouterr().out
    assert rc == 0
    assert "RMS reprojection error:" in text and "per-image RMS" in text
    assert "calibrated 10 of 10 images" in text and "img_para_003.png" in text and "wrote" in text
    assert "rejected:" not in text
    assert "xi on its bound 1 (mirror=catadioptric" in text and "xi supported by these images: 0.9" in text
    # two near-equal minima of the profile (issue 14.11): both reported, neither claimed as the answer
    m = re.search(r"the profile has 2 minima the images do not choose between: xi (1\.0\d\d) \(delta chi2 0\.00\), "
                  r"xi (1\.2\d\d) \(delta chi2 (0\.\d\d)\)", text)
    assert m and float(m.group(3)) < 1.0, text
    rms = float(text.split("RMS reprojection error:")[1].split()[0])
    assert rms < 0.5
    cam = read_camera_file(out)
    assert cam.xi == 1.0
    cal = yaml.safe_load(out.read_text())["calibration"]
    assert cal["mirror"] == "catadioptric" and cal["xi_at_bound"] is True
    assert cal["xi_supported_range"]["lo"] < 1 < cal["xi_supported_range"]["hi"]
    minima = cal["xi_supported_range"]["minima"]
    assert [round(mm["xi"], 1) for mm in minima[:2]] == [1.0, 1.2] and minima[0]["delta_chi2"] == 0.0
    report = tmp_path / "camera_report.png"
    assert f"wrote {report}" in text
    assert report.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and report.stat().st_size > 20_000


@pytest.mark.slow
def test_cli_mirror_option(tmp_path, capsys):
    out = tmp_path / "camera.yaml"
    assert main([str(MEI), "mirror=parabolic", f"out={out}"]) == 0
    assert "xi held at 1 (mirror=parabolic)" in capsys.readouterr().out
    assert read_camera_file(out).xi == 1.0
    assert "mirror='cone'" in _cli_error([str(MEI), "mirror=cone"], capsys)


def _cli_error(args, capsys) -> str:
    rc = main(args)
    cap = capsys.readouterr()
    assert rc != 0
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("softgrasp: error: ")
    assert "Traceback" not in cap.err
    return lines[0]


def test_cli_help(capsys):
    """--help (or -h) prints the usage as plain text and exits 0, whatever else is given."""
    for args in (["--help"], ["-h"], [str(MEI), "--help"]):
        assert main(args) == 0
        cap = capsys.readouterr()
        assert cap.out.startswith("usage: python -m softgrasp calibrate <image folder>")
        assert "board=COLSxROWS" in cap.out and "mirror=TYPE" in cap.out
        assert "``" not in cap.out and ":mod:" not in cap.out and cap.err == ""


def test_cli_bad_input(tmp_path, capsys):
    assert "no such folder" in _cli_error([str(tmp_path / "missing")], capsys)
    assert "no image folder" in _cli_error([], capsys)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert "no images" in _cli_error([str(empty)], capsys)
    assert "COLSxROWS" in _cli_error([str(MEI), "board=8by6"], capsys)
    assert "COLSxROWS" in _cli_error([str(MEI), "board=8x"], capsys)
    assert "at least 3" in _cli_error([str(MEI), "board=2x6"], capsys)
    assert "square_mm" in _cli_error([str(MEI), "square_mm=-4"], capsys)
    assert "square_mm" in _cli_error([str(MEI), "square_mm=abc"], capsys)
    assert "unknown option" in _cli_error([str(MEI), "bord=8x6"], capsys)
    assert "unknown parameter" in _cli_error([str(MEI), "fix=skew,zeta"], capsys)


def test_cli_refuses_a_bad_out_before_fitting(tmp_path, capsys):
    """Checked before the ~6 s of detection and fitting, with the key and the reason."""
    assert "out=/proc/x.yaml: cannot write in /proc" in _cli_error([str(MEI), "out=/proc/x.yaml"], capsys)
    assert f"out={tmp_path}: is a folder; give a file name" in _cli_error([str(MEI), f"out={tmp_path}"], capsys)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert "is not a folder" in _cli_error([str(MEI), f"out={blocker}/camera.yaml"], capsys)


@pytest.mark.slow
def test_cli_too_few_usable_views(tmp_path, capsys):
    folder = tmp_path / "few"
    cam = CameraModel(fx=100.0, fy=100.0)
    paths = _sim_views(cam, folder, 1.0)
    for p in paths[2:]:
        p.unlink()
    cv2.imwrite(str(folder / "blank.png"), np.full((480, 640, 3), 128, np.uint8))
    (folder / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    line = _cli_error([str(folder), "board=8x6", "square_mm=42", f"out={tmp_path / 'c.yaml'}"], capsys)
    assert "only 2 usable view(s)" in line and "need at least 3" in line
    assert "blank.png: no 8x6 chessboard found" in line
    assert "broken.png: cannot be read as an image" in line
    assert not (tmp_path / "c.yaml").exists() and not (tmp_path / "c_report.png").exists()


def test_flags_from_fix():
    assert flags_from_fix(()) == 0
    assert flags_from_fix(["skew", "XI"]) == FIX_FLAGS["skew"] | FIX_FLAGS["xi"]
    with pytest.raises(ValueError, match="unknown parameter"):
        flags_from_fix(["nope"])


def test_calibrate_images_rejects_a_bad_board():
    with pytest.raises(ValueError, match="board"):
        calibrate_images([], board=(2, 6))


@pytest.mark.slow
def test_images_that_exclude_the_mirrors_range_get_a_warning(capsys):
    """Exact corners of a ξ = 1.4 camera (a fisheye-like unified model) with the distortion
    held, so ξ is determined: the catadioptric default stops at its bound ξ = 1, and the
    report says the images exclude [0, 1] and suggests mirror=free, which recovers 1.4."""
    from softgrasp.camera.calibration import Detection
    from softgrasp.tools.calibrate import _xi_lines
    from tests.test_omni_refine import POSES, _project as project_board

    truth = CameraModel(width=1280, height=1024, fx=300.0, fy=300.0, cx=640.0, cy=512.0, xi=1.4)
    dets = []
    for k, p in enumerate(POSES):
        rv, tv = board_pose_facing(*p[:3], BOARD, SQUARE, p[3], p[4])
        dets.append(Detection(f"synthetic_{k}.png", (1280, 1024), project_board(truth, rv, tv), "sb"))
    fix = ("skew", "k1", "k2", "p1", "p2")
    cat = calibrate_detections(dets, BOARD, SQUARE, fixed=fix)
    free = calibrate_detections(dets, BOARD, SQUARE, fixed=fix, mirror="free")
    assert cat.camera.xi == 1.0 and cat.xi_at_bound
    assert cat.xi_support.lo > 1.0
    text = "\n".join(_xi_lines(cat))
    assert "warning: the images exclude xi in [0, 1]" in text and "mirror=free" in text
    assert free.camera.xi == pytest.approx(1.4, abs=1e-6) and free.rms_px < 1e-6
    assert "warning" not in "\n".join(_xi_lines(free))


@pytest.mark.slow
def test_the_pipeline_runs_on_the_calibrated_real_camera(tmp_path, mei_cal):
    """A lab's first step after calibrating: the simulator and the whole pipeline on its
    own camera file (the Mei camera: 1280x1024, ξ = 1, k1 = -0.064).  The scan curve comes
    from the calibrated model, and the cones match the exact ones: measured at n = 12
    IoU vs the exact-cone hull 0.9995, bearing error std 0.0026° (max 0.007°)."""
    from softgrasp.pipeline import run_pipeline

    from .conftest import compose_cfg

    cam_file = write_camera_file(tmp_path / "camera.yaml", mei_cal)
    cfg = compose_cfg([f"camera.file={cam_file}", "object=rect_prism", "n=12", "execute=dryrun",
                       "object.pose.x_mm=13", "object.pose.y_mm=-8", "object.pose.yaw_deg=17",
                       "recording.images=false", "recording.plots=false"])
    res = run_pipeline(cfg, tmp_path / "run", progress=False)
    assert res["status"] == "ok"
    m = res["metrics"]
    assert m["iou_vs_exact"] > 0.995
    assert m["bearing_error_std_deg"] < 0.01
    assert res["edges"]["n_real"] == 4


def test_profile_minima_are_every_local_minimum_lowest_first():
    """A profile with a side minimum 0.25 σ̂² above the best, and a falling end cut by the limit."""
    from softgrasp.camera.refine import profile_minima
    xi = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    sse = [2.0, 2.5, 1.0, 3.0, 1.5, 4.0]
    assert profile_minima(xi, sse, 2.0) == [(0.2, 0.0), (0.4, 0.25), (0.0, 0.5)]
    assert profile_minima([1.0], [3.0], 1.0) == [(1.0, 0.0)]
    assert profile_minima([], [], 1.0) == []
