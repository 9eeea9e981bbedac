"""Datasets of recorded views: the folder format of docs/formats.md.

A dataset is a folder::

    dataset.yaml      format, camera block, grasp plane height, optional truth
    poses.csv         view,x_mm,y_mm,z_mm,yaw_deg,image  (one row per view)
    images/000.png    8-bit 3-channel PNG (or JPEG: images/000.jpg), BGR as cv2.imwrite writes it

Two optional extensions of the format, both ground truth that only a simulator (or
a motion-capture system) knows, and both ignored by a reader that does not know
them: ``truth.height_mm`` in dataset.yaml (the object's height, for the grasp
execution), and the poses.csv columns ``true_x_mm,true_y_mm,true_z_mm,true_yaw_deg``
(all four or none): where the camera really was when the arm reported ``x_mm, ...``
(the exact-cone metrics of a replay need them).  A ``provenance:`` mapping in
dataset.yaml (how the dataset was made) is kept as written.

Views at several heights (issue 15): poses.csv rows whose ``z_mm`` differ are one slice per
height (heights equal to :data:`HEIGHT_DECIMALS` decimals of a mm are one), and an object that
is not a prism carries ``truth.sections`` in dataset.yaml: ``[{z_mm, cross_section_mm,
corners}, ...]``, its exact section at each recorded height (every row's height must be listed).

Frames and units (docs/frames.md): poses are the camera centre in the world frame
(x east, y north, z up, mm; table top z = 0) and the hand yaw in degrees,
counter-clockwise about +z.  The truth cross-section is in world mm, in the
grasp plane, counter-clockwise.

Reading is strict and never unpickles: YAML through yaml's safe loader (libyaml's
CSafeLoader when installed: a circle's 2048-point truth loads 20x faster) and
``yaml.compose`` only to find line numbers (once per file), the CSV through the csv module,
images through ``cv2.imdecode``.  Every refusal is an
:class:`~softgrasp.errors.InputError` naming the file and, where there is one,
the line (poses.csv lines as a text editor numbers them: the header is line 1).
Images are checked at read time: every image is decoded once and kept, so a
dataset that loads is a dataset that replays (they are small: 36 views of
640×480 are 33 MB decoded).
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import io
import math
import os  # noqa: F401 - tests patch dataset.os.replace to crash a write midway
import re
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any, Sequence

import cv2
import numpy as np
import yaml

from softgrasp.io.atomic import write_bytes, write_text
from softgrasp.camera.model import CameraModel
from softgrasp.errors import InputError

__all__ = [
    "FORMAT", "POSE_COLUMNS", "TRUE_POSE_COLUMNS", "BACKGROUND_COLUMN", "PNG_SMALL", "ViewRecord", "Dataset", "read_dataset", "write_dataset",
    "resolve_dataset", "dataset_roots", "atomic_write_bytes", "atomic_write_text", "yaml_key_line", "IMAGE_SUFFIXES",
    "JPEG_SAMPLING", "TruthSection", "HEIGHT_DECIMALS", "height_key",
]

FORMAT = "softgrasp-dataset/1"
POSE_COLUMNS = ("view", "x_mm", "y_mm", "z_mm", "yaw_deg", "image")
TRUE_POSE_COLUMNS = ("true_x_mm", "true_y_mm", "true_z_mm", "true_yaw_deg")  # optional, all or none
BACKGROUND_COLUMN = "background"  # optional: the empty scene at the view's pose (a row may leave it empty)
#: cv2.imencode flags of the smallest lossless PNG for noisy camera images (measured on
#: noise=paper views of 640x480: 355 KB, against 394 KB at OpenCV's default and 401 KB at
#: level 9: zlib's matching finds nothing in sensor noise, per-row filter choice does)
PNG_SMALL = (cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_ALL_FILTERS,
             cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY)
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_IEND = b"\x00\x00\x00\x00IEND\xaeB`\x82"
_JPEG_SOI, _JPEG_SOS, _JPEG_EOI = b"\xff\xd8\xff", b"\xff\xda", b"\xff\xd9"
#: the image files a dataset may hold, by their name's ending (the ending says the format)
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
#: JPEG chroma subsampling (Y:Cb:Cr) -> OpenCV's sampling-factor flag.  4:2:2 (half the horizontal
#: chroma resolution) is what a USB webcam's MJPG stream usually is (ffmpeg: yuvj422p); 4:2:0 (half
#: in both directions) OpenCV's own default and most JPEG files'; 4:4:4 none
JPEG_SAMPLING = {"420": getattr(cv2, "IMWRITE_JPEG_SAMPLING_FACTOR_420", None),
                 "422": getattr(cv2, "IMWRITE_JPEG_SAMPLING_FACTOR_422", None),
                 "444": getattr(cv2, "IMWRITE_JPEG_SAMPLING_FACTOR_444", None)}


#: rows whose z_mm agree to this many decimals of a mm are one height (one slice): the rule
#: softgrasp/stages/slices.py groups a run's views by (its _Z_DECIMALS; a test keeps them equal)
HEIGHT_DECIMALS = 3


def height_key(z_mm: float) -> float:
    """The height a row (or a section) counts at: z_mm rounded to :data:`HEIGHT_DECIMALS` decimals."""
    return round(float(z_mm), HEIGHT_DECIMALS)


def _is_jpeg_name(rel: str) -> bool:
    return rel.lower().endswith((".jpg", ".jpeg"))


@dataclass
class ViewRecord:
    """One row of poses.csv.

    Attributes:
        view: the view id (unique in a dataset; capture order is the row order).
        x_mm, y_mm, z_mm: camera centre, world frame, mm.
        yaw_deg: hand yaw, degrees counter-clockwise about +z (0 = image-up is north).
        image: the image file, relative to the dataset folder, '/'-separated.
        true_pose: (x_mm, y_mm, z_mm, yaw_deg) where the camera really was, when
            known (a simulator's truth), else None.
        background: the image of the empty scene at this pose (relative, like ``image``),
            or None (the optional ``background`` column; empty in a row without one).
    """

    view: int
    x_mm: float
    y_mm: float
    z_mm: float
    yaw_deg: float
    image: str
    true_pose: tuple[float, float, float, float] | None = None
    background: str | None = None


@dataclass
class TruthSection:
    """One entry of dataset.yaml's ``truth.sections``: the object's exact section at one height.

    Attributes:
        z_mm: the height, mm above the table (a height poses.csv rows are at).
        cross_section_mm: (N, 2) world mm, CCW by convention.
        corners: per vertex, whether it is a real edge of the object, or None (unknown).
    """

    z_mm: float
    cross_section_mm: np.ndarray
    corners: list[bool] | None = None


#: the file write_dataset writes a truth mesh to
MESH_FILE = "object.obj"


@dataclass(frozen=True)
class TruthMesh:
    """A dataset's ``truth.mesh``: the OBJ file's name in the folder and its convex pieces, each
    ((V, 3) vertices, world mm; (T, 3) triangles, counter-clockwise seen from outside)."""

    file: str
    pieces: tuple[tuple[np.ndarray, np.ndarray], ...]


@dataclass
class Dataset:
    """A dataset read by :func:`read_dataset`.

    Attributes:
        root: the dataset folder.
        camera: the camera model of every view.
        grasp_plane_z_mm: height of the camera centre above the table, mm.
        views: the poses, in file (capture) order.
        truth_cross_section_mm: (N, 2) world mm, CCW, or None when unknown.
        truth_object: a label such as "rect_prism", or None.
        truth_corners: per vertex of the cross-section, whether it is a real edge
            of the object (False for the polygon approximating a circle), or None.
        truth_height_mm: the object's height, mm, or None.
        provenance: how the dataset was made (dataset.yaml's ``provenance:``), or None.
        truth_sections: the exact sections at the recorded heights (``truth.sections``, in the
            file's order) of an object that is not a prism, or None; ``truth_cross_section_mm`` is
            then its footprint (what it covers seen from above).
        truth_mesh: the object's true shape for physics (``truth.mesh``: an OBJ file in the folder,
            world mm, a convex piece a group), or None.
    """

    root: Path
    camera: CameraModel
    grasp_plane_z_mm: float
    views: list[ViewRecord]
    truth_cross_section_mm: np.ndarray | None = None
    truth_object: str | None = None
    truth_corners: list[bool] | None = None
    truth_height_mm: float | None = None
    provenance: dict | None = None
    truth_sections: list[TruthSection] | None = None
    truth_mesh: "TruthMesh | None" = None
    _images: list[np.ndarray] | None = field(default=None, repr=False, compare=False)
    _backgrounds: list[np.ndarray | None] | None = field(default=None, repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.views)

    def image_path(self, i: int) -> Path:
        """Absolute path of the image of ``views[i]`` (i is a position, not a view id)."""
        return self.root / self.views[i].image

    def load_image(self, i: int) -> np.ndarray:
        """The image of ``views[i]`` (i is a position, not a view id): (H, W, 3) uint8 BGR.

        Returns a copy of the image decoded (and checked) at read time, so callers
        may change it freely.
        """
        if self._images is not None:
            return self._images[i].copy()
        # Only reached for a Dataset built by hand: no poses.csv line to name.
        return _load_checked_image(self.root, self.views[i].image, self.camera,
                                   self.root / "poses.csv", None)

    def load_background(self, i: int) -> np.ndarray | None:
        """The background (empty scene) of ``views[i]``, a copy, or None when the row has none."""
        if self._backgrounds is not None:
            b = self._backgrounds[i]
            return None if b is None else b.copy()
        rel = self.views[i].background
        return None if rel is None else _load_checked_image(self.root, rel, self.camera, self.root / "poses.csv",
                                                            None, what="background")


# --------------------------------------------------------------- file writes
# Kept under their old names for callers of this module.
atomic_write_bytes = write_bytes
atomic_write_text = write_text


# ---------------------------------------------------------------- YAML lines
_ALIAS = {"fx": "K", "fy": "K", "cx": "K", "cy": "K", "skew": "K"}
_SafeLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # safe either way: plain YAML types only


@functools.lru_cache(maxsize=4)
def _compose(text: str):
    """The node tree of a YAML text (cached: every refusal's line number reuses it)."""
    try:
        return yaml.compose(text, Loader=_SafeLoader)
    except yaml.YAMLError:
        return None


def yaml_key_line(text: str, message_or_key: str) -> int | None:
    """1-based line of a dotted key (``camera.K``) in a YAML text, or None.

    ``message_or_key`` may be an error message that starts with the dotted key, as
    CameraModel.from_dict's do ("camera.xi: ..."); the deepest key found is used.
    Only ``yaml.compose`` is run: it builds nodes, never Python objects.
    """
    m = re.match(r"\s*([A-Za-z_][\w.]*)", message_or_key)
    if not m:
        return None
    return _yaml_path_line(text, [_ALIAS.get(part, part) for part in m.group(1).split(".")])


def _yaml_path_line(text: str, path: Sequence[str | int]) -> int | None:
    """1-based line of the node at ``path`` in a YAML text (mapping keys and sequence positions, e.g.
    ``("truth", "sections", 2, "cross_section_mm", 5)``), or of the deepest part of it found; None
    when not even the first is.  A key's line is the key's; a sequence item's, the item's."""
    node = _compose(text)
    line = None
    for part in path:
        if isinstance(part, int):
            if not isinstance(node, yaml.SequenceNode) or not 0 <= part < len(node.value):
                break
            node = node.value[part]
            line = node.start_mark.line + 1
            continue
        if not isinstance(node, yaml.MappingNode):
            break
        for k, v in node.value:
            if isinstance(k, yaml.ScalarNode) and k.value == part:
                line, node = k.start_mark.line + 1, v
                break
        else:
            break
    return line


# ------------------------------------------------------------------ reading
def _finite(value: Any, what: str, path: Path, line: int | None) -> float:
    """A finite float, or InputError naming ``what``; booleans are not numbers."""
    if isinstance(value, bool):
        raise InputError(path, f"{what}: {value!r} is not a number", line)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(path, f"{what}: {value!r} is not a number", line) from None
    if not math.isfinite(x):
        raise InputError(path, f"{what}: {value!r} is not a finite number", line)
    return x


def _read_yaml(path: Path) -> tuple[dict, str]:
    if not path.is_file():
        raise InputError(path, "missing: a dataset folder needs dataset.yaml and poses.csv")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(path, f"cannot read: {e}") from None
    try:
        doc = yaml.load(text, Loader=_SafeLoader)  # noqa: S506 - a safe loader
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        raise InputError(path, f"not valid YAML: {getattr(e, 'problem', None) or e}",
                         None if mark is None else mark.line + 1) from None
    if not isinstance(doc, dict):
        raise InputError(path, "must be a YAML mapping (format:, camera:, grasp_plane_z_mm:, ...)", 1)
    return doc, text


def _parse_yaml(root: Path) -> tuple[CameraModel, float, np.ndarray | None, str | None, list[bool] | None,
                                     float | None, dict | None, list[TruthSection] | None, "TruthMesh | None"]:
    path = root / "dataset.yaml"
    doc, text = _read_yaml(path)

    def line_of(key: str) -> int | None:
        return yaml_key_line(text, key)

    fmt = doc.get("format")
    if fmt is None:
        raise InputError(path, f"missing 'format:' (expected {FORMAT!r})", 1)
    if fmt != FORMAT:
        raise InputError(path, f"unknown format {fmt!r}; this reader knows {FORMAT!r}", line_of("format"))
    cam_block = doc.get("camera")
    if not isinstance(cam_block, dict):
        raise InputError(path, "missing 'camera:' block (model, image_size, K, D, xi)",
                         line_of("camera") or 1)
    try:
        camera = CameraModel.from_dict(cam_block, where="camera")
    except ValueError as e:
        raise InputError(path, str(e), line_of(str(e))) from None
    if "grasp_plane_z_mm" not in doc:
        raise InputError(path, "missing 'grasp_plane_z_mm:' (height of the camera centre above the table, mm)", 1)
    z = _finite(doc["grasp_plane_z_mm"], "grasp_plane_z_mm", path, line_of("grasp_plane_z_mm"))
    if z <= 0:
        raise InputError(path, f"grasp_plane_z_mm: {z} must be above the table (> 0 mm)", line_of("grasp_plane_z_mm"))
    truth = doc.get("truth")
    xs = obj = corners = height = None
    if truth is not None:
        if not isinstance(truth, dict):
            raise InputError(path, "truth: must be a mapping (cross_section_mm, object, corners)", line_of("truth"))
        if truth.get("cross_section_mm") is not None:
            ln = line_of("truth.cross_section_mm")
            pts = truth["cross_section_mm"]
            if not isinstance(pts, list) or len(pts) < 3:
                raise InputError(path, "truth.cross_section_mm: need a list of at least 3 [x, y] points", ln)
            rows = []
            for k, p in enumerate(pts):
                if not isinstance(p, (list, tuple)) or len(p) != 2:
                    raise InputError(path, f"truth.cross_section_mm[{k}]: need [x, y], got {p!r}", ln)
                rows.append([_finite(c, f"truth.cross_section_mm[{k}]", path, ln) for c in p])
            xs = np.asarray(rows, dtype=float)
        if truth.get("object") is not None:
            obj = str(truth["object"])
        if truth.get("corners") is not None:
            ln = line_of("truth.corners")
            c = truth["corners"]
            if not isinstance(c, list) or not all(isinstance(b, bool) for b in c):
                raise InputError(path, "truth.corners: need a list of true/false, one per cross-section vertex", ln)
            if xs is None or len(c) != len(xs):
                n = "no" if xs is None else len(xs)
                raise InputError(path, f"truth.corners: {len(c)} flags for {n} cross-section vertices", ln)
            corners = list(c)
        if truth.get("height_mm") is not None:
            ln = line_of("truth.height_mm")
            height = _finite(truth["height_mm"], "truth.height_mm", path, ln)
            if height <= 0:
                raise InputError(path, f"truth.height_mm: {height:g} must be > 0", ln)
    sections = None
    if truth is not None and truth.get("sections") is not None:
        sections = _parse_sections(truth["sections"], xs is not None, height, path, text)
    mesh = None
    if truth is not None and truth.get("mesh") is not None:
        mesh = _parse_mesh(root, truth["mesh"], path, line_of("truth.mesh"))
    prov = doc.get("provenance")
    if prov is not None and not isinstance(prov, dict):
        raise InputError(path, "provenance: must be a mapping", line_of("provenance"))
    return camera, z, xs, obj, corners, height, prov, sections, mesh


def _parse_mesh(root: Path, rel: Any, path: Path, line: int | None) -> TruthMesh:
    """``truth.mesh``: an OBJ file in the dataset folder (world mm), each group a convex piece that
    encloses volume (its faces turned outward), as MuJoCo simulates it."""
    from softgrasp.io.mesh import read_obj_pieces
    from softgrasp.solids import hull_excess

    if not isinstance(rel, str) or not _safe_relpath(rel):
        raise InputError(path, f"truth.mesh: need a file name inside the dataset folder, got {rel!r}", line)
    f = root / rel
    if not f.is_file():
        raise InputError(path, f"truth.mesh: {rel} is not in the dataset folder", line)
    pieces = read_obj_pieces(f)
    for i, (V, T) in enumerate(pieces):
        vol, excess = hull_excess(V, T)
        if not vol > 1e-9:
            raise InputError(f, f"piece {i} ({len(V)} vertices) encloses no volume "
                                f"({'its faces turn inward' if vol < 0 else 'flat or open'}): each group must be "
                                "a closed convex piece, faces counter-clockwise seen from outside")
        if excess > 1e-6:  # MuJoCo would simulate its hull, not it
            raise InputError(f, f"piece {i} is not convex: its convex hull holds {100 * excess:.2f} % more volume "
                                "(split it into convex pieces, a group each)")
    return TruthMesh(rel, tuple(pieces))


def _parse_sections(items: Any, has_footprint: bool, height: float | None, path: Path,
                    text: str) -> list[TruthSection]:
    """``truth.sections``, checked: a list of {z_mm, cross_section_mm[, corners]} with distinct heights
    (to :data:`HEIGHT_DECIMALS` decimals) within the object, each section at least 3 finite [x, y]
    points; InputError naming the entry and the line of what is wrong."""
    def line(*parts) -> int | None:
        return _yaml_path_line(text, ("truth", "sections", *parts))

    if not has_footprint:
        raise InputError(path, "truth.sections: needs truth.cross_section_mm too (the object's footprint, seen "
                               "from above: the one cross-section a reader that knows no sections uses)", line())
    if not isinstance(items, list) or not items:
        raise InputError(path, "truth.sections: need a list of {z_mm, cross_section_mm} entries, one per height",
                         line())
    out: list[TruthSection] = []
    first: dict[float, int] = {}
    for k, item in enumerate(items):
        what = f"truth.sections[{k}]"
        if not isinstance(item, dict):
            raise InputError(path, f"{what}: need a mapping {{z_mm, cross_section_mm}}, got {item!r}", line(k))
        if item.get("z_mm") is None:
            raise InputError(path, f"{what}: missing z_mm (the height of the section, mm above the table)", line(k))
        z = _finite(item["z_mm"], f"{what}.z_mm", path, line(k, "z_mm"))
        if z < 0 or (height is not None and z > height):
            top = "" if height is None else f" and truth.height_mm={height:g}"
            raise InputError(path, f"{what}.z_mm: {z:g} mm is outside the object (between the table, 0 mm,{top})",
                             line(k, "z_mm"))
        key = height_key(z)
        if key in first:
            j = first[key]
            raise InputError(path, f"{what}.z_mm: {z:g} mm is listed twice (also truth.sections[{j}], line "
                                   f"{line(j, 'z_mm')}): one section per height", line(k, "z_mm"))
        first[key] = k
        pts = item.get("cross_section_mm")
        if not isinstance(pts, list) or len(pts) < 3:
            raise InputError(path, f"{what}.cross_section_mm: need a list of at least 3 [x, y] points",
                             line(k, "cross_section_mm") if pts is not None else line(k))
        rows = []
        for j, p in enumerate(pts):
            ln = line(k, "cross_section_mm", j)
            if not isinstance(p, (list, tuple)) or len(p) != 2:
                raise InputError(path, f"{what}.cross_section_mm[{j}]: need [x, y], got {p!r}", ln)
            rows.append([_finite(c, f"{what}.cross_section_mm[{j}]", path, ln) for c in p])
        corners = item.get("corners")
        if corners is not None:
            ln = line(k, "corners")
            if not isinstance(corners, list) or not all(isinstance(b, bool) for b in corners):
                raise InputError(path, f"{what}.corners: need a list of true/false, one per vertex", ln)
            if len(corners) != len(rows):
                raise InputError(path, f"{what}.corners: {len(corners)} flags for {len(rows)} vertices", ln)
            corners = list(corners)
        out.append(TruthSection(z, np.asarray(rows, dtype=float), corners))
    return out


def _safe_relpath(rel: str) -> bool:
    """True when ``rel`` stays inside the dataset folder (relative, no '..')."""
    p = PurePosixPath(rel.replace("\\", "/"))
    return bool(rel) and not p.is_absolute() and ".." not in p.parts and not re.match(r"^[A-Za-z]:", rel)


def _load_checked_image(root: Path, rel: str, camera: CameraModel, csv_path: Path,
                        line: int | None, what: str = "image") -> np.ndarray:
    """Decode one view's image (or background), refusing anything but an 8-bit 3-channel image of the
    camera's size: a PNG, or a JPEG when its name ends in .jpg or .jpeg (the name says the format)."""
    f = root / rel
    kind = "JPEG" if _is_jpeg_name(rel) else "PNG"
    what = f"{what} {rel!r}"
    if not f.is_file():
        raise InputError(csv_path, f"{what} does not exist", line)
    data = f.read_bytes()
    if len(data) == 0:
        raise InputError(csv_path, f"{what} is an empty file (0 bytes)", line)
    if kind == "PNG":
        if not data.startswith(_PNG_SIGNATURE):
            raise InputError(csv_path, f"{what} is not a PNG file", line)
        # A PNG ends with its IEND chunk; decoders may return a partial image from a
        # truncated file, so look for it explicitly (some writers pad after it).
        if data.rfind(_PNG_IEND) == -1:
            raise InputError(csv_path, f"{what} is truncated or corrupt (no PNG end chunk)", line)
    else:
        if not data.startswith(_JPEG_SOI):
            raise InputError(csv_path, f"{what} is not a JPEG file", line)
        # libjpeg fills a truncated scan with grey and only warns: the end-of-image marker must
        # follow the last start-of-scan (markers are never byte-stuffed, so neither occurs inside
        # the compressed data; an EXIF thumbnail's end marker comes before the main scan)
        if data.rfind(_JPEG_EOI) < data.rfind(_JPEG_SOS):
            raise InputError(csv_path, f"{what} is truncated or corrupt (no JPEG end-of-image marker after "
                                       "its last scan)", line)
    # IMREAD_UNCHANGED: the pixels as recorded (a JPEG's EXIF orientation is not applied)
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise InputError(csv_path, f"{what} does not decode (corrupt {kind})", line)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        ch = 1 if img.ndim == 2 else img.shape[2]
        bits = img.dtype.itemsize * 8
        raise InputError(csv_path, f"{what} is {bits}-bit {ch}-channel; need 8-bit 3-channel colour", line)
    h, w = img.shape[:2]
    if (w, h) != (camera.width, camera.height):
        raise InputError(csv_path, f"{what} is {w}x{h}, but camera.image_size is "
                                   f"{camera.width}x{camera.height}", line)
    return img


def _parse_poses(root: Path) -> tuple[list[ViewRecord], list[int]]:
    """Rows of poses.csv and the line of each (header = line 1)."""
    path = root / "poses.csv"
    if not path.is_file():
        raise InputError(path, "missing: a dataset folder needs dataset.yaml and poses.csv")
    try:
        text = path.read_text(encoding="utf-8-sig")  # tolerate a spreadsheet's BOM
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(path, f"cannot read: {e}") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = next(reader)
    except StopIteration:
        raise InputError(path, f"empty file; expected the header {','.join(POSE_COLUMNS)}", 1) from None
    except csv.Error as e:
        raise InputError(path, f"not valid CSV: {e}", 1) from None
    names = [h.strip() for h in header]
    missing = [c for c in POSE_COLUMNS if c not in names]
    if missing:
        raise InputError(path, f"missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                               f"(header must have {','.join(POSE_COLUMNS)})", 1)
    dup = sorted({n for n in names if names.count(n) > 1 and n in POSE_COLUMNS})
    if dup:
        raise InputError(path, f"column {', '.join(dup)} appears twice in the header", 1)
    col = {c: names.index(c) for c in POSE_COLUMNS}
    has_true = [c in names for c in TRUE_POSE_COLUMNS]
    if any(has_true) and not all(has_true):
        missing = [c for c, h in zip(TRUE_POSE_COLUMNS, has_true) if not h]
        raise InputError(path, f"true-pose columns come all four or none; missing {', '.join(missing)}", 1)
    tcol = [names.index(c) for c in TRUE_POSE_COLUMNS] if all(has_true) else None
    if names.count(BACKGROUND_COLUMN) > 1:
        raise InputError(path, f"column {BACKGROUND_COLUMN} appears twice in the header", 1)
    bcol = names.index(BACKGROUND_COLUMN) if BACKGROUND_COLUMN in names else None
    views: list[ViewRecord] = []
    lines: list[int] = []
    seen: dict[int, int] = {}
    while True:
        try:
            row = next(reader)
        except StopIteration:
            break
        except csv.Error as e:
            raise InputError(path, f"not valid CSV: {e}", reader.line_num) from None
        line = reader.line_num
        if not row or all(not c.strip() for c in row):
            continue  # blank lines carry nothing
        if len(row) != len(names):
            raise InputError(path, f"{len(row)} fields, the header has {len(names)}", line)
        raw_view = row[col["view"]].strip()
        if not re.fullmatch(r"[+]?\d+", raw_view):
            raise InputError(path, f"view: {raw_view!r} is not a non-negative integer id", line)
        view = int(raw_view)
        if view in seen:
            raise InputError(path, f"duplicate view id {view} (first on line {seen[view]})", line)
        seen[view] = line
        nums = [_finite(row[col[c]].strip(), c, path, line) for c in ("x_mm", "y_mm", "z_mm", "yaw_deg")]
        image = row[col["image"]].strip()
        if not _safe_relpath(image):
            raise InputError(path, f"image: {image!r} must be a path relative to the dataset folder", line)
        true_pose = None
        if tcol is not None:
            true_pose = tuple(_finite(row[i].strip(), c, path, line) for i, c in zip(tcol, TRUE_POSE_COLUMNS))
        background = None
        if bcol is not None and row[bcol].strip():
            background = row[bcol].strip()
            if not _safe_relpath(background):
                raise InputError(path, f"background: {background!r} must be a path relative to the dataset folder",
                                 line)
            background = background.replace("\\", "/")
        views.append(ViewRecord(view, *nums, image=image.replace("\\", "/"), true_pose=true_pose,
                                background=background))
        lines.append(line)
    if not views:
        raise InputError(path, "no views (only a header)", 1)
    return views, lines


def read_dataset(folder: str | Path) -> Dataset:
    """Read and check a dataset folder (docs/formats.md); every image is decoded and checked.

    Raises:
        InputError: naming the file and line of the first problem found — a missing
            dataset.yaml or poses.csv, an unknown ``format``, a bad camera block, a
            missing column, a non-numeric or non-finite number, a duplicate view id,
            or an image that is missing, empty, not a PNG (not a JPEG, for a name ending in
            .jpg or .jpeg), truncated, corrupt, not 8-bit 3-channel, or of another size than
            ``camera.image_size``; a bad ``truth.sections`` entry (no z_mm, a height twice, a
            coordinate that is not finite, ...), or a row at a height it does not list.
    """
    root = Path(folder)
    if not root.is_dir():
        raise InputError(root, "not a dataset folder (no such directory)")
    camera, z, xs, obj, corners, height, prov, sections, mesh = _parse_yaml(root)
    views, lines = _parse_poses(root)
    csv_path = root / "poses.csv"
    if sections is not None:  # a slice at every row's height: the truth of each (else the replay could not judge it)
        listed = {height_key(s.z_mm) for s in sections}
        for v, ln in zip(views, lines):
            if height_key(v.z_mm) not in listed:
                raise InputError(csv_path, f"z_mm: {v.z_mm:g} mm, but dataset.yaml's truth.sections has no section "
                                           f"at that height (listed: {', '.join(f'{h:g}' for h in sorted(listed))} mm)",
                                 ln)
    images = [_load_checked_image(root, v.image, camera, csv_path, ln) for v, ln in zip(views, lines)]
    backgrounds = [None if v.background is None else
                   _load_checked_image(root, v.background, camera, csv_path, ln, what="background")
                   for v, ln in zip(views, lines)]
    return Dataset(root=root, camera=camera, grasp_plane_z_mm=z, views=views,
                   truth_cross_section_mm=xs, truth_object=obj, truth_corners=corners,
                   truth_height_mm=height, provenance=prov, truth_sections=sections, truth_mesh=mesh,
                   _images=images,
                   _backgrounds=backgrounds)


# ------------------------------------------------------------------ writing
def _is_dataset(folder: Path) -> bool:
    """True when ``folder`` holds a dataset.yaml of our format (so it may be overwritten)."""
    try:
        doc = yaml.safe_load((folder / "dataset.yaml").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return False
    return isinstance(doc, dict) and doc.get("format") == FORMAT


def _old_images(folder: Path) -> set[str]:
    try:
        rows = list(csv.DictReader(io.StringIO((folder / "poses.csv").read_text(encoding="utf-8-sig"))))
    except (OSError, UnicodeDecodeError, csv.Error):
        return set()
    return {r[k].strip() for r in rows for k in ("image", BACKGROUND_COLUMN)
            if r.get(k) and _safe_relpath(r[k].strip())}


def write_dataset(folder: str | Path, camera: CameraModel, grasp_plane_z_mm: float,
                  views: Sequence[ViewRecord], images: Sequence[np.ndarray],
                  truth_cross_section_mm: np.ndarray | Sequence[Sequence[float]] | None = None,
                  truth_object: str | None = None, truth_corners: Sequence[bool] | None = None,
                  truth_height_mm: float | None = None, provenance: dict | None = None,
                  png_params: Sequence[int] = (),
                  backgrounds: Sequence[np.ndarray | None] | None = None, jpeg_quality: int = 95,
                  jpeg_sampling: str = "422", truth_sections: Sequence[TruthSection] | None = None,
                  truth_mesh: Sequence[tuple[np.ndarray, np.ndarray]] | None = None) -> Path:
    """Write a dataset folder; every file atomically (images, then poses.csv, then dataset.yaml).

    Args:
        folder: created if missing; an existing non-empty folder must already be a
            softgrasp dataset (it is then replaced: images its poses.csv listed and
            the new one does not are removed).
        camera: the camera model of every view.
        grasp_plane_z_mm: camera centre height above the table, mm (> 0).
        views: one per image; ``image`` is the path written, relative to ``folder``; its ending
            says the format: ``.png`` (lossless), ``.jpg`` or ``.jpeg`` (lossy, ``jpeg_quality``).
        images: (H, W, 3) uint8 BGR, H×W = camera.image_size.
        truth_cross_section_mm: optional (N, 2) world mm, CCW.
        truth_object: optional label.
        truth_corners: optional, one bool per cross-section vertex.
        truth_height_mm: optional object height, mm (> 0).
        provenance: optional mapping written as dataset.yaml's ``provenance:``
            (plain YAML types: how the dataset was made).
        png_params: cv2.imencode flags of the PNGs, e.g. :data:`PNG_SMALL` (lossless either way).
        backgrounds: optional, one per view: the empty scene at its pose ((H, W, 3) uint8 BGR, the
            image's size) or None; written at the view's ``background`` path (default
            ``backgrounds/<image's file name>``).  The ``background`` column is written when any view
            has one (left empty in the others' rows).
        jpeg_quality: the JPEG quality (1-100, OpenCV's scale) of the images and backgrounds
            written as .jpg/.jpeg: about 80 is what an MJPG webcam gives, 95 OpenCV's default.
        jpeg_sampling: their chroma subsampling, ``"422"`` (a USB webcam's MJPG), ``"420"``
            (OpenCV's default) or ``"444"`` (none): :data:`JPEG_SAMPLING`.
        truth_sections: optional, an object that is not a prism: its exact section at each height the
            views are at (:class:`TruthSection`; written ascending in z as ``truth.sections``), with
            ``truth_cross_section_mm`` its footprint.  Every view's z_mm must be one of theirs.
        truth_mesh: optional, the object's true shape as convex pieces ((V, 3) world mm, (T, 3)
            triangles turned outward): written as ``object.obj`` (a group each), ``truth.mesh``.

    The true-pose columns are written when every view has a ``true_pose``.

    Raises:
        InputError: the folder is not empty and not a softgrasp dataset.
        ValueError: inconsistent arguments (counts, sizes, ids, non-finite numbers).
    """
    root = Path(folder)
    _check_target(root)
    if isinstance(jpeg_quality, bool) or not (isinstance(jpeg_quality, (int, np.integer)) and 1 <= jpeg_quality <= 100):
        raise ValueError(f"jpeg_quality must be an integer in 1..100, got {jpeg_quality!r}")
    if str(jpeg_sampling) not in JPEG_SAMPLING:
        raise ValueError(f"jpeg_sampling must be one of {', '.join(JPEG_SAMPLING)}, got {jpeg_sampling!r}")
    rels = _check_views(camera, grasp_plane_z_mm, views, images)
    views, brels, bimgs = _check_backgrounds(camera, views, rels, backgrounds)
    doc: dict[str, Any] = {"format": FORMAT, "camera": camera.to_dict(),
                           "grasp_plane_z_mm": float(grasp_plane_z_mm)}
    truth = _truth_block(truth_cross_section_mm, truth_object, truth_corners, truth_height_mm)
    if truth_sections is not None:
        truth["sections"] = _sections_block(truth_sections, truth, views)
    if truth_mesh is not None:
        truth["mesh"] = MESH_FILE
    if truth:
        doc["truth"] = truth
    if provenance is not None:
        doc["provenance"] = dict(provenance)
    with_true = _with_true_poses(views)

    old = _old_images(root) if root.is_dir() else set()
    stale_mesh = truth_mesh is None and _is_dataset(root) and (root / MESH_FILE).is_file()  # ours, now unlisted
    root.mkdir(parents=True, exist_ok=True)
    jpeg = (int(jpeg_quality), str(jpeg_sampling))
    _write_images(root, rels, images, png_params, jpeg)
    _write_images(root, [r for r in brels if r is not None], [b for b in bimgs if b is not None], png_params, jpeg)
    if truth_mesh is not None:
        from softgrasp.io.mesh import write_obj

        write_obj(root / MESH_FILE, list(truth_mesh), "the object's true shape, world mm (dataset.yaml truth.mesh)")
    atomic_write_text(root / "poses.csv", _poses_csv(views, rels, with_true, brels))
    # dataset.yaml last: a folder only looks like a (new) dataset once everything is in place.
    atomic_write_text(root / "dataset.yaml",
                      yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100))
    _remove_stale(root, old - set(rels) - {r for r in brels if r is not None} | ({MESH_FILE} if stale_mesh else set()))
    return root


def _check_target(root: Path) -> None:
    """Refuse to write over anything but a missing folder, an empty one or a softgrasp dataset."""
    if root.exists() and not root.is_dir():
        raise InputError(root, "exists and is not a folder; refusing to overwrite it")
    if root.is_dir() and any(root.iterdir()) and not _is_dataset(root):
        raise InputError(root, "exists, is not empty and is not a softgrasp dataset; refusing to overwrite it")


def _check_pixels(img, what: str, view: int, camera: CameraModel) -> None:
    """An image (or background) to write: (H, W, 3) uint8 BGR of the camera's size, else ValueError."""
    a = np.asarray(img)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"view {view}: {what} must be (H, W, 3) uint8 BGR, got {a.dtype} {a.shape}")
    if a.shape[:2] != (camera.height, camera.width):
        raise ValueError(f"view {view}: {what} is {a.shape[1]}x{a.shape[0]}, camera is "
                         f"{camera.width}x{camera.height}")


def _check_views(camera: CameraModel, grasp_plane_z_mm: float, views: Sequence[ViewRecord],
                 images: Sequence[np.ndarray]) -> list[str]:
    """The views' image paths ('/'-separated) after checking the camera, the plane height and
    every view and image against them; ValueError naming the first problem."""
    if len(views) != len(images):
        raise ValueError(f"{len(views)} views but {len(images)} images")
    if not views:
        raise ValueError("a dataset needs at least one view")
    camera.validate("camera")
    if not (math.isfinite(grasp_plane_z_mm) and grasp_plane_z_mm > 0):
        raise ValueError(f"grasp_plane_z_mm must be finite and > 0, got {grasp_plane_z_mm}")
    ids = [int(v.view) for v in views]
    if len(set(ids)) != len(ids):
        raise ValueError(f"duplicate view ids in {ids}")
    rels = [v.image.replace("\\", "/") for v in views]
    if len(set(rels)) != len(rels):
        raise ValueError("two views share an image file")
    for v, rel, img in zip(views, rels, images):
        if not _safe_relpath(rel) or not rel.lower().endswith(IMAGE_SUFFIXES):
            raise ValueError(f"view {v.view}: image {v.image!r} must be a relative .png or .jpg path")
        for name in ("x_mm", "y_mm", "z_mm", "yaw_deg"):
            if not math.isfinite(float(getattr(v, name))):
                raise ValueError(f"view {v.view}: {name} is not finite")
        _check_pixels(img, "image", v.view, camera)
    return rels


def _truth_block(cross_section_mm: np.ndarray | Sequence[Sequence[float]] | None, label: str | None,
                 corners: Sequence[bool] | None, height_mm: float | None) -> dict[str, Any]:
    """dataset.yaml's ``truth:`` mapping (empty when nothing is known); ValueError on bad values."""
    truth: dict[str, Any] = {}
    if cross_section_mm is not None:
        xs = np.asarray(cross_section_mm, dtype=float)
        if xs.ndim != 2 or xs.shape[1] != 2 or len(xs) < 3 or not np.all(np.isfinite(xs)):
            raise ValueError("truth_cross_section_mm must be (N >= 3, 2) finite mm")
        truth["cross_section_mm"] = [[float(x), float(y)] for x, y in xs]
    if label is not None:
        truth["object"] = str(label)
    if corners is not None:
        if cross_section_mm is None or len(corners) != len(truth["cross_section_mm"]):
            raise ValueError("truth_corners needs one flag per truth_cross_section_mm vertex")
        truth["corners"] = [bool(b) for b in corners]
    if height_mm is not None:
        if not (math.isfinite(float(height_mm)) and float(height_mm) > 0):
            raise ValueError(f"truth_height_mm must be finite and > 0, got {height_mm}")
        truth["height_mm"] = float(height_mm)
    return truth


def _sections_block(sections: Sequence[TruthSection], truth: dict[str, Any],
                    views: Sequence[ViewRecord]) -> list[dict[str, Any]]:
    """dataset.yaml's ``truth.sections`` (ascending in z); ValueError on what the reader would refuse."""
    if "cross_section_mm" not in truth:
        raise ValueError("truth_sections needs truth_cross_section_mm (the footprint) too")
    if not sections:
        raise ValueError("truth_sections must list at least one section")
    out, seen = [], set()
    for s in sorted(sections, key=lambda s: float(s.z_mm)):
        z = float(s.z_mm)
        top = truth.get("height_mm")
        if not (math.isfinite(z) and z >= 0 and (top is None or z <= top)):
            raise ValueError(f"truth_sections: z_mm {z} must be finite and within the object (0 to {top} mm)")
        if height_key(z) in seen:
            raise ValueError(f"truth_sections: two sections at {z:g} mm")
        seen.add(height_key(z))
        xs = np.asarray(s.cross_section_mm, dtype=float)
        if xs.ndim != 2 or xs.shape[1] != 2 or len(xs) < 3 or not np.all(np.isfinite(xs)):
            raise ValueError(f"truth_sections at {z:g} mm: cross_section_mm must be (N >= 3, 2) finite mm")
        row: dict[str, Any] = {"z_mm": z, "cross_section_mm": [[float(x), float(y)] for x, y in xs]}
        if s.corners is not None:
            if len(s.corners) != len(xs):
                raise ValueError(f"truth_sections at {z:g} mm: {len(s.corners)} corner flags for {len(xs)} vertices")
            row["corners"] = [bool(b) for b in s.corners]
        out.append(row)
    missing = sorted({height_key(v.z_mm) for v in views} - seen)
    if missing:
        raise ValueError(f"views at {', '.join(f'{z:g}' for z in missing)} mm have no section in truth_sections")
    return out


def _with_true_poses(views: Sequence[ViewRecord]) -> bool:
    """Whether poses.csv gets the true-pose columns: when every view has a true pose (all checked)."""
    with_true = all(v.true_pose is not None for v in views)
    if with_true:
        for v in views:
            if len(v.true_pose) != 4 or not all(math.isfinite(float(t)) for t in v.true_pose):
                raise ValueError(f"view {v.view}: true_pose must be 4 finite numbers, got {v.true_pose}")
    return with_true


def _write_images(root: Path, rels: Sequence[str], images: Sequence[np.ndarray], png_params: Sequence[int],
                  jpeg_params: tuple[int, str] = (95, "422")) -> None:
    """Each image at its path under ``root``, as a PNG or (.jpg, .jpeg) a JPEG of (quality, chroma
    subsampling) ``jpeg_params`` (atomically, one by one)."""
    quality, sampling = jpeg_params
    for rel, img in zip(rels, images):
        jpeg = _is_jpeg_name(rel)
        if jpeg:
            params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)]
            if JPEG_SAMPLING[sampling] is None:
                raise ValueError(f"this OpenCV ({cv2.__version__}) cannot choose a JPEG's chroma subsampling "
                                 f"(jpeg_sampling={sampling})")
            params += [cv2.IMWRITE_JPEG_SAMPLING_FACTOR, int(JPEG_SAMPLING[sampling])]
        else:
            params = [int(p) for p in png_params]
        ok, buf = cv2.imencode(".jpg" if jpeg else ".png", np.ascontiguousarray(img), params)
        if not ok:
            raise ValueError(f"cannot encode {rel} as {'JPEG' if jpeg else 'PNG'}")
        atomic_write_bytes(root / rel, buf.tobytes())


def _poses_csv(views: Sequence[ViewRecord], rels: Sequence[str], with_true: bool,
               brels: Sequence[str | None] | None = None) -> str:
    """The text of poses.csv: the header, then one row per view in the given order."""
    with_bg = brels is not None and any(b is not None for b in brels)
    out = io.StringIO(newline="")
    w = csv.writer(out, lineterminator="\n")
    w.writerow(POSE_COLUMNS + (TRUE_POSE_COLUMNS if with_true else ()) + ((BACKGROUND_COLUMN,) if with_bg else ()))
    for k, (v, rel) in enumerate(zip(views, rels)):
        # repr() is the shortest text that reads back as the same float: exact round trip.
        w.writerow([int(v.view), repr(float(v.x_mm)), repr(float(v.y_mm)), repr(float(v.z_mm)),
                    repr(float(v.yaw_deg)), rel]
                   + ([repr(float(t)) for t in v.true_pose] if with_true else [])
                   + ([brels[k] or ""] if with_bg else []))
    return out.getvalue()


def _check_backgrounds(camera: CameraModel, views: Sequence[ViewRecord], rels: Sequence[str],
                       backgrounds: Sequence[np.ndarray | None] | None
                       ) -> tuple[list[ViewRecord], list[str | None], list[np.ndarray | None]]:
    """The views with their background paths set, the paths ('/'-separated or None) and the images;
    ValueError naming the first problem (a count, a path, a size, a path shared with another file)."""
    n = len(views)
    if backgrounds is None:
        backgrounds = [None] * n
    if len(backgrounds) != n:
        raise ValueError(f"{n} views but {len(backgrounds)} backgrounds")
    out_views, brels = [], []
    for v, rel, b in zip(views, rels, backgrounds):
        if b is None:
            out_views.append(dataclasses.replace(v, background=None))
            brels.append(None)
            continue
        br = (v.background or f"backgrounds/{PurePosixPath(rel).name}").replace("\\", "/")
        if not _safe_relpath(br) or not br.lower().endswith(IMAGE_SUFFIXES):
            raise ValueError(f"view {v.view}: background {v.background!r} must be a relative .png or .jpg path")
        _check_pixels(b, "background", v.view, camera)
        out_views.append(dataclasses.replace(v, background=br))
        brels.append(br)
    used = [r for r in brels if r is not None]
    if len(set(used)) != len(used) or set(used) & set(rels):
        raise ValueError("a background shares its file with another background or an image")
    return out_views, brels, list(backgrounds)


def _remove_stale(root: Path, stale_rels: set[str]) -> None:
    """Remove the images a replaced dataset listed and the new one does not (never outside ``root``)."""
    for rel in sorted(stale_rels):
        stale = root / rel
        try:
            if stale.resolve().is_relative_to(root.resolve()):
                stale.unlink(missing_ok=True)
        except OSError:
            pass  # a file that cannot be removed stays: the new dataset does not list it


# ---------------------------------------------------------------- resolving
def dataset_roots() -> list[Path]:
    """Folders searched for datasets by name: the repository's ``datasets/`` (a
    checkout: the package's parent folder) and ``softgrasp/datasets`` (a wheel,
    where pyproject force-includes them)."""
    pkg = Path(__file__).resolve().parents[1]  # softgrasp/
    return [p for p in (pkg.parent / "datasets", pkg / "datasets") if p.is_dir()]


def resolve_dataset(name_or_path: str | Path) -> Path:
    """A dataset folder from a path, or from a name under :func:`dataset_roots`.

    Raises:
        InputError: neither exists; the message lists the available dataset names.
    """
    p = Path(name_or_path).expanduser()
    if p.exists():
        return p
    roots = dataset_roots()
    for r in roots:
        cand = r / str(name_or_path)
        if cand.is_dir():
            return cand
    names = sorted({d.name for r in roots for d in r.iterdir() if d.is_dir() and (d / "dataset.yaml").is_file()})
    where = ", ".join(str(r) for r in roots) or "no datasets/ folder found"
    raise InputError(str(name_or_path), f"no such dataset folder, and no dataset of that name in {where}; "
                                        f"available: {', '.join(names) if names else 'none'}")
