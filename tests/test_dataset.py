"""Dataset folders (docs/formats.md): round trip, and every refusal names the file and the line."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

import softgrasp.io.dataset as dsmod
from softgrasp.camera.model import CameraModel
from softgrasp.io.dataset import (
    FORMAT, Dataset, ViewRecord, read_dataset, resolve_dataset, write_dataset,
)
from softgrasp.errors import InputError

W, H = 64, 48  # small images keep the fixtures fast; the format has no size of its own


def _camera() -> CameraModel:
    return CameraModel(width=W, height=H, fx=20.5, fy=20.25, cx=31.75, cy=23.5, xi=0.95,
                       dist=(0.01, -0.002, 1e-4, -2e-4))


def _views(n: int = 4) -> list[ViewRecord]:
    return [ViewRecord(view=i, x_mm=200.0 * np.cos(i), y_mm=200.0 * np.sin(i) + 0.1, z_mm=69.0,
                       yaw_deg=10.0 * i + 0.125, image=f"images/{i:03d}.png") for i in range(n)]


def _images(n: int = 4) -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    return [rng.integers(0, 256, (H, W, 3), dtype=np.uint8) for _ in range(n)]


TRI = [[0.0, 0.0], [60.0, 0.0], [0.0, 60.0]]


@pytest.fixture
def ds(tmp_path) -> Path:
    root = tmp_path / "ds"
    write_dataset(root, _camera(), 69.0, _views(), _images(), truth_cross_section_mm=TRI,
                  truth_object="tri_prism", truth_corners=[True, True, True])
    return root


def _lines(p: Path) -> list[str]:
    return p.read_text().splitlines()


def _set_line(p: Path, lineno: int, text: str) -> None:
    lines = _lines(p)
    lines[lineno - 1] = text
    p.write_text("\n".join(lines) + "\n")


def _refused(root: Path, *needles: str, file: str, line: int | None) -> InputError:
    with pytest.raises(InputError) as ei:
        read_dataset(root)
    e = ei.value
    msg = str(e)
    assert Path(e.path) == root / file, msg
    assert e.line == line, msg
    expected_prefix = f"{root / file}:{line}: " if line is not None else f"{root / file}: "
    assert msg.startswith(expected_prefix), msg
    for n in needles:
        assert n in msg, msg
    return e


# ----------------------------------------------------------------- round trip
def test_round_trip(ds):
    d = read_dataset(ds)
    assert isinstance(d, Dataset) and d.root == ds
    assert d.camera == _camera()
    assert d.grasp_plane_z_mm == 69.0
    assert d.views == _views()  # floats written with repr(): exact
    assert len(d) == 4
    for i, img in enumerate(_images()):
        got = d.load_image(i)
        assert got.dtype == np.uint8 and got.shape == (H, W, 3)
        assert np.array_equal(got, img)
    got = d.load_image(0)
    got[:] = 0  # a copy: the dataset's own image is untouched
    assert np.array_equal(d.load_image(0), _images()[0])
    assert np.array_equal(d.truth_cross_section_mm, np.array(TRI))
    assert d.truth_object == "tri_prism" and d.truth_corners == [True, True, True]
    doc = yaml.safe_load((ds / "dataset.yaml").read_text())
    assert doc["format"] == FORMAT and doc["camera"] == _camera().to_dict()
    assert _lines(ds / "poses.csv")[0] == "view,x_mm,y_mm,z_mm,yaw_deg,image"
    assert not [p for p in ds.rglob("*") if p.name.endswith(".tmp")]


def test_round_trip_without_truth(tmp_path):
    root = write_dataset(tmp_path / "plain", _camera(), 50.0, _views(2), _images(2))
    d = read_dataset(root)
    assert d.truth_cross_section_mm is None and d.truth_object is None and d.truth_corners is None
    assert "truth" not in yaml.safe_load((root / "dataset.yaml").read_text())


def test_columns_in_any_order_and_blank_lines(ds):
    p = ds / "poses.csv"
    rows = [r.split(",") for r in _lines(p)]
    order = [5, 4, 3, 2, 1, 0]
    p.write_text("\n".join(",".join(r[k] for k in order) for r in rows) + "\n\n")
    assert read_dataset(ds).views == _views()


# ------------------------------------------------------------ dataset.yaml
def test_missing_dataset_yaml(ds):
    (ds / "dataset.yaml").unlink()
    _refused(ds, "missing", file="dataset.yaml", line=None)


def test_missing_poses_csv(ds):
    (ds / "poses.csv").unlink()
    _refused(ds, "missing", file="poses.csv", line=None)


def test_not_a_folder(tmp_path):
    with pytest.raises(InputError, match="no such directory"):
        read_dataset(tmp_path / "nothing")


def test_unknown_format(ds):
    p = ds / "dataset.yaml"
    text = p.read_text().replace(f"format: {FORMAT}", "format: softgrasp-dataset/2")
    p.write_text("# a comment line first\n" + text)
    _refused(ds, "unknown format 'softgrasp-dataset/2'", FORMAT, file="dataset.yaml", line=2)


def test_missing_format(ds):
    p = ds / "dataset.yaml"
    p.write_text("\n".join(l for l in _lines(p) if not l.startswith("format:")) + "\n")
    _refused(ds, "missing 'format:'", file="dataset.yaml", line=1)


def test_bad_camera_block_names_the_key_line(ds):
    p = ds / "dataset.yaml"
    lines = _lines(p)
    k = next(i for i, l in enumerate(lines) if l.strip().startswith("xi:"))
    lines[k] = "  xi: .nan"
    p.write_text("\n".join(lines) + "\n")
    _refused(ds, "camera.xi", "finite", file="dataset.yaml", line=k + 1)


def test_camera_block_with_a_bad_K(ds):
    p = ds / "dataset.yaml"
    doc = yaml.safe_load(p.read_text())
    doc["camera"]["K"] = [[1, 0], [0, 1]]
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    k = next(i for i, l in enumerate(_lines(p)) if l.strip().startswith("K:"))
    _refused(ds, "camera.K", "3x3", file="dataset.yaml", line=k + 1)


def test_camera_block_missing_a_key(ds):
    p = ds / "dataset.yaml"
    doc = yaml.safe_load(p.read_text())
    del doc["camera"]["image_size"]
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    k = next(i for i, l in enumerate(_lines(p)) if l.startswith("camera:"))
    _refused(ds, "missing key 'image_size'", file="dataset.yaml", line=k + 1)


def test_grasp_plane_not_a_number(ds):
    p = ds / "dataset.yaml"
    lines = _lines(p)
    k = next(i for i, l in enumerate(lines) if l.startswith("grasp_plane_z_mm:"))
    lines[k] = "grasp_plane_z_mm: high"
    p.write_text("\n".join(lines) + "\n")
    _refused(ds, "grasp_plane_z_mm", "not a number", file="dataset.yaml", line=k + 1)


def test_truth_corners_must_match_the_vertices(ds):
    p = ds / "dataset.yaml"
    doc = yaml.safe_load(p.read_text())
    doc["truth"]["corners"] = [True, False]
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    k = next(i for i, l in enumerate(_lines(p)) if l.strip().startswith("corners:"))
    _refused(ds, "truth.corners", "2 flags for 3", file="dataset.yaml", line=k + 1)


def test_invalid_yaml(ds):
    (ds / "dataset.yaml").write_text("format: softgrasp-dataset/1\ncamera: [unclosed\n")
    _refused(ds, "not valid YAML", file="dataset.yaml", line=3)


def test_yaml_is_never_unpickled(ds, tmp_path):
    marker = tmp_path / "pwned"
    p = ds / "dataset.yaml"
    p.write_text(f"!!python/object/apply:os.system ['touch {marker}']\n")
    _refused(ds, "not valid YAML", file="dataset.yaml", line=1)
    assert not marker.exists()


# ---------------------------------------------------------------- poses.csv
def test_missing_column(ds):
    p = ds / "poses.csv"
    rows = [r.split(",") for r in _lines(p)]
    p.write_text("\n".join(",".join(r[:4] + r[5:]) for r in rows) + "\n")  # drop yaw_deg
    _refused(ds, "missing column yaw_deg", file="poses.csv", line=1)


def test_nan_in_a_row(ds):
    p = ds / "poses.csv"
    _set_line(p, 3, "1,nan,5.0,69.0,10.0,images/001.png")
    _refused(ds, "x_mm", "'nan'", "not a finite number", file="poses.csv", line=3)


def test_infinite_number(ds):
    _set_line(ds / "poses.csv", 4, "2,1.0,5.0,69.0,-inf,images/002.png")
    _refused(ds, "yaw_deg", "not a finite number", file="poses.csv", line=4)


def test_non_numeric_number(ds):
    _set_line(ds / "poses.csv", 5, "3,1.0,5.0,sixty-nine,0,images/003.png")
    _refused(ds, "z_mm", "'sixty-nine' is not a number", file="poses.csv", line=5)


def test_line_numbers_count_blank_and_header_lines(ds):
    p = ds / "poses.csv"
    lines = _lines(p)
    lines.insert(2, "")  # a blank line 3: the row after it is line 4 in an editor
    lines[3] = "1,1.0,5.0,69.0,oops,images/001.png"
    p.write_text("\n".join(lines) + "\n")
    _refused(ds, "yaw_deg", file="poses.csv", line=4)


def test_duplicate_view_id(ds):
    _set_line(ds / "poses.csv", 4, "0,1.0,5.0,69.0,0,images/002.png")
    _refused(ds, "duplicate view id 0", "first on line 2", file="poses.csv", line=4)


def test_bad_view_id(ds):
    _set_line(ds / "poses.csv", 2, "zero,1.0,5.0,69.0,0,images/000.png")
    _refused(ds, "view", "not a non-negative integer", file="poses.csv", line=2)


def test_wrong_field_count(ds):
    _set_line(ds / "poses.csv", 3, "1,1.0,5.0,69.0,0")
    _refused(ds, "5 fields, the header has 6", file="poses.csv", line=3)


def test_no_views(ds):
    p = ds / "poses.csv"
    p.write_text(_lines(p)[0] + "\n")
    _refused(ds, "no views", file="poses.csv", line=1)


def test_empty_poses_file(ds):
    (ds / "poses.csv").write_text("")
    _refused(ds, "empty file", file="poses.csv", line=1)


def test_image_path_outside_the_folder(ds):
    _set_line(ds / "poses.csv", 2, "0,1.0,5.0,69.0,0,../outside.png")
    _refused(ds, "relative to the dataset folder", file="poses.csv", line=2)


# ------------------------------------------------------------------ images
def test_missing_image(ds):
    (ds / "images" / "002.png").unlink()
    _refused(ds, "images/002.png", "does not exist", file="poses.csv", line=4)


def test_truncated_png(ds):
    p = ds / "images" / "001.png"
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    _refused(ds, "images/001.png", "truncated", file="poses.csv", line=3)


def test_corrupt_png_body(ds):
    p = ds / "images" / "001.png"
    data = bytearray(p.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 64] = bytes(64)  # a damaged IDAT: the CRC no longer matches
    p.write_bytes(bytes(data))
    _refused(ds, "images/001.png", "does not decode", file="poses.csv", line=3)


def test_file_that_is_not_a_png(ds):
    ok, jpg = cv2.imencode(".jpg", _images(1)[0])
    (ds / "images" / "003.png").write_bytes(jpg.tobytes())
    _refused(ds, "images/003.png", "is not a PNG", file="poses.csv", line=5)


def test_text_file_named_png(ds):
    (ds / "images" / "000.png").write_text("hello")
    _refused(ds, "images/000.png", "is not a PNG", file="poses.csv", line=2)


def test_empty_image_file(ds):
    (ds / "images" / "000.png").write_bytes(b"")
    _refused(ds, "images/000.png", "empty file", file="poses.csv", line=2)


def test_image_of_the_wrong_size(ds):
    cv2.imwrite(str(ds / "images" / "002.png"), np.zeros((H, W + 1, 3), np.uint8))
    _refused(ds, "images/002.png", f"is {W + 1}x{H}", f"camera.image_size is {W}x{H}", file="poses.csv", line=4)


@pytest.mark.parametrize("img, what", [
    (np.zeros((H, W), np.uint8), "8-bit 1-channel"),
    (np.zeros((H, W, 4), np.uint8), "8-bit 4-channel"),
    (np.zeros((H, W, 3), np.uint16), "16-bit 3-channel"),
])
def test_image_not_8bit_3channel(ds, img, what):
    cv2.imwrite(str(ds / "images" / "001.png"), img)
    _refused(ds, "images/001.png", what, file="poses.csv", line=3)


# ------------------------------------------------------------------ writing
def test_write_refuses_a_foreign_non_empty_folder(tmp_path):
    root = tmp_path / "notes"
    root.mkdir()
    (root / "thesis.tex").write_text("precious")
    with pytest.raises(InputError, match="not a softgrasp dataset"):
        write_dataset(root, _camera(), 69.0, _views(1), _images(1))
    assert (root / "thesis.tex").read_text() == "precious"
    assert sorted(p.name for p in root.iterdir()) == ["thesis.tex"]


def test_write_into_an_empty_folder_and_over_a_dataset(tmp_path, ds):
    empty = tmp_path / "empty"
    empty.mkdir()
    write_dataset(empty, _camera(), 69.0, _views(1), _images(1))
    assert len(read_dataset(empty)) == 1
    # Over an existing dataset: replaced, and images the new one does not list go.
    write_dataset(ds, _camera(), 70.0, _views(2), _images(2))
    d = read_dataset(ds)
    assert len(d) == 2 and d.grasp_plane_z_mm == 70.0 and d.truth_object is None
    assert sorted(p.name for p in (ds / "images").iterdir()) == ["000.png", "001.png"]


def test_write_is_atomic(tmp_path, monkeypatch, ds):
    """A crash while writing leaves every file whole: the old one or the new one."""
    before = (ds / "dataset.yaml").read_bytes()
    real_replace = os.replace

    def crash_on_yaml(src, dst):
        if str(dst).endswith("dataset.yaml"):
            raise OSError("disk full")
        real_replace(src, dst)

    monkeypatch.setattr(dsmod.os, "replace", crash_on_yaml)
    with pytest.raises(OSError, match="disk full"):
        write_dataset(ds, _camera(), 70.0, _views(), _images())
    monkeypatch.undo()
    assert (ds / "dataset.yaml").read_bytes() == before
    assert not [p for p in ds.rglob("*") if p.name.endswith(".tmp")]
    assert len(read_dataset(ds)) == 4  # still a whole, readable dataset


@pytest.mark.parametrize("kw, match", [
    ({"views": _views(2), "images": _images(3)}, "2 views but 3 images"),
    ({"images": [np.zeros((H, W), np.uint8)] * 4}, r"\(H, W, 3\) uint8"),
    ({"images": [np.zeros((H + 2, W, 3), np.uint8)] * 4}, "camera is"),
    ({"views": [ViewRecord(0, 0, 0, 69, 0, "a.png"), ViewRecord(0, 0, 0, 69, 0, "b.png")],
      "images": _images(2)}, "duplicate view ids"),
    ({"views": [ViewRecord(0, float("nan"), 0, 69, 0, "a.png")], "images": _images(1)}, "not finite"),
    ({"views": [ViewRecord(0, 0, 0, 69, 0, "/abs.png")], "images": _images(1)}, "relative .png"),
    ({"truth_corners": [True]}, "one flag per"),
])
def test_write_refuses_inconsistent_arguments(tmp_path, kw, match):
    args = {"views": _views(), "images": _images()} | kw
    with pytest.raises(ValueError, match=match):
        write_dataset(tmp_path / "x", _camera(), 69.0, **args)


# ---------------------------------------------------------------- resolving
def test_resolve_dataset_by_path_and_by_name(ds, tmp_path, monkeypatch):
    assert resolve_dataset(ds) == ds
    assert resolve_dataset(str(ds)) == ds
    root = tmp_path / "repo_datasets"
    root.mkdir()
    (root / "rect_prism_paper").mkdir()
    (root / "rect_prism_paper" / "dataset.yaml").write_text("format: softgrasp-dataset/1\n")
    (root / "calib_images").mkdir()
    monkeypatch.setattr(dsmod, "dataset_roots", lambda: [root])
    monkeypatch.chdir(tmp_path)
    assert resolve_dataset("rect_prism_paper") == root / "rect_prism_paper"
    with pytest.raises(InputError) as ei:
        resolve_dataset("tri_prism_paper")
    msg = str(ei.value)
    assert msg.startswith("tri_prism_paper: ") and "available: rect_prism_paper" in msg
    assert "calib_images" not in msg  # only folders with a dataset.yaml are datasets


def test_dataset_roots_is_the_repository_datasets_folder():
    roots = dsmod.dataset_roots()
    repo = Path(__file__).resolve().parents[1] / "datasets"
    assert repo in roots
    assert resolve_dataset("mei-parabolic-calib") == repo / "mei-parabolic-calib"


# ----------------------------------------------------------------- backgrounds
def _with_backgrounds(tmp_path):
    root = tmp_path / "bg"
    bgs = [img[::-1].copy() if i in (0, 2) else None for i, img in enumerate(_images())]
    write_dataset(root, _camera(), 69.0, _views(), _images(), backgrounds=bgs)
    return root, bgs


def test_backgrounds_for_some_views_round_trip(tmp_path):
    root, bgs = _with_backgrounds(tmp_path)
    lines = _lines(root / "poses.csv")
    assert lines[0].endswith(",background")
    assert lines[1].endswith(",backgrounds/000.png") and lines[2].endswith(",")  # view 1: none, field left empty
    d = read_dataset(root)
    assert [v.background for v in d.views] == ["backgrounds/000.png", None, "backgrounds/002.png", None]
    for i, b in enumerate(bgs):
        got = d.load_background(i)
        assert (got is None) if b is None else np.array_equal(got, b)
    # rewritten without backgrounds: no column, the old background files removed
    write_dataset(root, _camera(), 69.0, _views(), _images())
    assert "background" not in _lines(root / "poses.csv")[0] and not (root / "backgrounds/000.png").exists()


def test_replay_gives_the_backgrounds(tmp_path):
    from omegaconf import OmegaConf
    from softgrasp.hardware.replay import ReplayRig

    root, bgs = _with_backgrounds(tmp_path)
    rig = ReplayRig(OmegaConf.create({"dataset": str(root), "extra": {}}))
    poses = rig.planned_poses(4)
    frames = [rig.capture(i, p) for i, p in enumerate(poses)]
    assert frames[1].background is None and frames[3].background is None
    assert np.array_equal(frames[0].background, bgs[0]) and np.array_equal(frames[2].background, bgs[2])


@pytest.mark.parametrize("damage, needle", [
    ("missing", "background 'backgrounds/002.png' does not exist"),
    ("garbage", "background 'backgrounds/002.png' is not a PNG file"),
    ("size", "background 'backgrounds/002.png' is 32x48"),
])
def test_a_bad_background_is_refused_naming_file_and_line(tmp_path, damage, needle):
    root, _ = _with_backgrounds(tmp_path)
    f = root / "backgrounds/002.png"
    if damage == "missing":
        f.unlink()
    elif damage == "garbage":
        f.write_bytes(b"not a png")
    else:
        cv2.imwrite(str(f), np.zeros((H, W // 2, 3), np.uint8))
    _refused(root, needle, file="poses.csv", line=4)


def test_a_background_path_outside_the_folder_is_refused(tmp_path):
    root, _ = _with_backgrounds(tmp_path)
    p = root / "poses.csv"
    _set_line(p, 2, _lines(p)[1].rsplit(",", 1)[0] + ",../x.png")
    _refused(root, "background: '../x.png' must be a path relative", file="poses.csv", line=2)


# ------------------------------------------------------------------- JPEG
def _jpeg_views(n: int = 4, suffix: str = "jpg") -> list[ViewRecord]:
    return [dataclasses.replace(v, image=f"images/{v.view:03d}.{suffix}") for v in _views(n)]


def _cv2_jpeg(img: np.ndarray, quality: int, sampling) -> np.ndarray:
    """What OpenCV's own JPEG round trip gives: the answer a dataset's JPEG must decode to."""
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality, cv2.IMWRITE_JPEG_SAMPLING_FACTOR, sampling])
    assert ok
    return cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)


@pytest.mark.parametrize("suffix", ["jpg", "jpeg", "JPG"])
def test_jpeg_images_and_backgrounds_round_trip(tmp_path, suffix):
    imgs = _images()
    bgs = [img[::-1].copy() for img in imgs]
    root = write_dataset(tmp_path / "j", _camera(), 69.0, _jpeg_views(suffix=suffix), imgs, backgrounds=bgs,
                         jpeg_quality=80)
    assert (root / f"images/000.{suffix}").read_bytes()[:3] == b"\xff\xd8\xff"  # a JPEG, as the name says
    assert _lines(root / "poses.csv")[1].endswith(f",images/000.{suffix},backgrounds/000.{suffix}")
    d = read_dataset(root)
    for i in range(4):  # 80, chroma 4:2:2 (the default): exactly OpenCV's round trip, not the originals
        assert np.array_equal(d.load_image(i), _cv2_jpeg(imgs[i], 80, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_422))
        assert np.array_equal(d.load_background(i), _cv2_jpeg(bgs[i], 80, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_422))
        assert not np.array_equal(d.load_image(i), imgs[i])  # lossy
    write_dataset(root, _camera(), 69.0, _jpeg_views(suffix=suffix), imgs, jpeg_quality=95, jpeg_sampling="420")
    d = read_dataset(root)
    assert np.array_equal(d.load_image(2), _cv2_jpeg(imgs[2], 95, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420))
    assert not (root / f"backgrounds/000.{suffix}").exists()


def test_png_and_jpeg_views_in_one_dataset(tmp_path):
    views = [dataclasses.replace(v, image=f"images/{v.view:03d}.{'png' if v.view % 2 else 'jpg'}") for v in _views()]
    d = read_dataset(write_dataset(tmp_path / "mixed", _camera(), 69.0, views, _images(), jpeg_sampling="444"))
    assert np.array_equal(d.load_image(1), _images()[1])  # the PNG: lossless
    assert np.array_equal(d.load_image(0), _cv2_jpeg(_images()[0], 95, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444))


@pytest.fixture
def jds(tmp_path) -> Path:
    return write_dataset(tmp_path / "jds", _camera(), 69.0, _jpeg_views(), _images())


def test_truncated_jpeg(jds):
    p = jds / "images" / "001.jpg"
    p.write_bytes(p.read_bytes()[:-300])
    _refused(jds, "images/001.jpg", "truncated or corrupt (no JPEG end-of-image marker", file="poses.csv", line=3)


def test_a_png_named_jpg_is_not_a_jpeg(jds):
    ok, png = cv2.imencode(".png", _images(1)[0])
    (jds / "images" / "002.jpg").write_bytes(png.tobytes())
    _refused(jds, "images/002.jpg", "is not a JPEG file", file="poses.csv", line=4)


def test_a_jpeg_without_its_image_does_not_decode(jds):
    (jds / "images" / "000.jpg").write_bytes(b"\xff\xd8\xff" + bytes(20) + b"\xff\xd9")
    _refused(jds, "images/000.jpg", "does not decode (corrupt JPEG)", file="poses.csv", line=2)


def test_a_grey_jpeg_is_refused(jds):
    ok, grey = cv2.imencode(".jpg", _images(1)[0][..., 0])
    (jds / "images" / "003.jpg").write_bytes(grey.tobytes())
    _refused(jds, "images/003.jpg", "is 8-bit 1-channel; need 8-bit 3-channel colour", file="poses.csv", line=5)


@pytest.mark.parametrize("kw, match", [
    ({"jpeg_quality": 0}, "jpeg_quality must be an integer in 1..100, got 0"),
    ({"jpeg_quality": 80.5}, "jpeg_quality must be an integer"),
    ({"jpeg_sampling": "411"}, "jpeg_sampling must be one of 420, 422, 444, got '411'"),
    ({"views": [ViewRecord(0, 0, 0, 69, 0, "a.bmp")], "images": _images(1)}, "must be a relative .png or .jpg path"),
])
def test_write_refuses_bad_jpeg_arguments(tmp_path, kw, match):
    args = {"views": _jpeg_views(), "images": _images()} | kw
    with pytest.raises(ValueError, match=match):
        write_dataset(tmp_path / "x", _camera(), 69.0, **args)
