"""Replay a recorded dataset (docs/formats.md) as a capture rig: ``capture=replay capture.dataset=<folder or name>``.

A name resolves under ``datasets/`` (:func:`softgrasp.io.dataset.resolve_dataset`); the
dataset is read with every refusal of :func:`softgrasp.io.dataset.read_dataset` (file and
line in the message) before the first view.  The rig gives perception exactly what
the recording rig gave it — the camera model, the reported pose and the image of each
view — so a replay's result.json has the same numbers as the run that recorded it.

- camera model: the dataset's (the calibrated model the recording used), or the run's
  ``camera`` config with ``capture.extra.camera: config`` (replay old images with a new
  calibration; the image size must match).
- truth: a :class:`~softgrasp.objects.SceneObject` from ``truth.cross_section_mm``
  (and ``truth.corners``; without them :func:`~softgrasp.objects.polygon_corners` decides), its height from
  ``truth.height_mm``, else ``capture.extra.truth_height_mm``, else twice the grasp
  plane's height (the paper's set-up: the camera at mid-height).  With the optional
  true-pose columns the rig also answers ``true_pose`` (the exact-cone metrics).
  A dataset with ``truth.sections`` (an object that is not a prism) gives a truth whose
  ``slice(z)`` is the listed section at z (:class:`~softgrasp.solids.ListedSections`; its
  ``polygon`` is ``truth.cross_section_mm``, the footprint); any other height is refused, naming
  it and the listed ones.
- poses: ``planned_poses(n)`` are the dataset's poses in file order, n at each height (rows
  whose ``z_mm`` agree to 0.001 mm are one height; one height is the usual dataset).  A height
  with N rows and n < N takes an evenly spaced subset of them, its rows' positions
  ``floor(k * N / n)`` for k = 0..n-1 (every third view for 12 of 36; the height's first view
  always in), so a full circle stays a full circle; n > N replays all N (the run's note says
  fewer views than asked).  ``capture.heights_mm`` set: only the rows at those heights
  (each one the dataset has).
- backgrounds: a view whose row has a ``background`` (the empty scene at its pose) gets it
  as ``Frame.background`` (``segment=background`` reads it); the others get None.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from softgrasp.camera.model import CameraModel
from softgrasp.io.dataset import Dataset, height_key, read_dataset, resolve_dataset
from softgrasp.errors import ConfigError, DeviceError
from softgrasp.objects import SceneObject, build_object
from softgrasp.solids import convex_piece, listed_sections
from softgrasp.hardware.base import CaptureRig, Frame, Pose

__all__ = ["ReplayRig", "subset_indices", "subset_per_height", "truth_object"]

log = logging.getLogger(__name__)


def subset_indices(n_total: int, n: int) -> list[int]:
    """Positions of n evenly spaced views among n_total: floor(k * n_total / n).

    >>> subset_indices(36, 12)[:4]
    [0, 3, 6, 9]
    >>> subset_indices(8, 8)
    [0, 1, 2, 3, 4, 5, 6, 7]
    """
    if not 1 <= n <= n_total:
        raise ValueError(f"need 1 <= n <= {n_total}, got {n}")
    return [k * n_total // n for k in range(n)]


def subset_per_height(heights: list[float], n: int) -> list[int]:
    """Positions of n evenly spaced views at each height, in file order: ``heights`` are the rows'
    (by :func:`~softgrasp.io.dataset.height_key`), and each height's rows are subset as
    :func:`subset_indices` does (all of them when it has n or fewer).

    >>> subset_per_height([30.0] * 4 + [60.0] * 4, 2)
    [0, 2, 4, 6]
    >>> subset_per_height([69.0] * 36, 12) == subset_indices(36, 12)
    True
    """
    if n < 1:
        raise ValueError(f"need n >= 1, got {n}")
    rows: dict[float, list[int]] = {}
    for i, z in enumerate(heights):
        rows.setdefault(height_key(z), []).append(i)
    picked = [at[k] for at in rows.values() for k in subset_indices(len(at), min(n, len(at)))]
    return sorted(picked)


class _Node(dict):
    """A dict with attribute access: what build_object reads from an object config."""

    __getattr__ = dict.__getitem__


def truth_object(ds: Dataset, default_height_mm: float | None = None) -> SceneObject | None:
    """The dataset's truth as a SceneObject (None without ``truth.cross_section_mm``)."""
    if ds.truth_cross_section_mm is None:
        return None
    height = ds.truth_height_mm or default_height_mm or 2.0 * ds.grasp_plane_z_mm
    # a plain mapping, not an OmegaConf node: wrapping a circle's 2048 vertices takes 1.5 s
    node = _Node(name=ds.truth_object or ds.root.name, kind="polygon",
                 vertices_mm=ds.truth_cross_section_mm.tolist(), height_mm=float(height),
                 pose=_Node(x_mm=0.0, y_mm=0.0, yaw_deg=0.0))
    try:
        obj = build_object(node)
    except ConfigError as e:
        raise ConfigError("capture.dataset", f"{ds.root / 'dataset.yaml'}: truth.cross_section_mm: {e}") from None
    if not np.array_equal(obj.polygon, ds.truth_cross_section_mm):
        # build_object orders the vertices counter-clockwise: keep the flags with their vertices
        flipped = obj.polygon.shape == ds.truth_cross_section_mm.shape and np.array_equal(
            obj.polygon, ds.truth_cross_section_mm[::-1])
        if not flipped:
            raise ConfigError("capture.dataset", "truth.cross_section_mm did not survive as given")
        corners = None if ds.truth_corners is None else ds.truth_corners[::-1]
    else:
        corners = ds.truth_corners
    if corners is not None:
        obj = dataclasses.replace(obj, corners=np.asarray(corners, bool))
    if ds.truth_sections is not None:  # not a prism: its exact section at each recorded height
        top = max(s.z_mm for s in ds.truth_sections)
        if top > height:
            raise ConfigError("capture.extra.truth_height_mm", f"{ds.root / 'dataset.yaml'}: the object is "
                                                               f"{height:g} mm tall, but truth.sections lists a "
                                                               f"section at {top:g} mm (give truth.height_mm)")
        solid = listed_sections(height, [(s.z_mm, s.cross_section_mm, s.corners) for s in ds.truth_sections])
        if ds.truth_mesh is not None:  # its true shape, for physics (execute=mujoco)
            solid = dataclasses.replace(solid, solids=tuple(convex_piece(V) for V, _ in ds.truth_mesh.pieces),
                                        kind=f"{ds.truth_object or 'object'} ({ds.truth_mesh.file})")
        obj = dataclasses.replace(obj, solid=solid)
    return obj



def _unused_overrides(camera_from_config: bool) -> list[str]:
    """A note naming the command line's overrides a replay does not read (the dataset's images already hold
    the scene, its noise and the camera they were taken with; its truth is the dataset's): ``object``,
    ``noise`` and, unless ``capture.extra.camera=config``, ``camera``.  They used to change nothing without a
    word (``camera.xi=1.2``, ``noise=heavy``, ``object=tri_prism`` on a rectangular prism's recording).  Only
    where Hydra composed the run (the command line, a sweep's job): a run from Python has no overrides."""
    from softgrasp.config import command_line_overrides

    task = command_line_overrides()
    groups = ("object", "noise") + (() if camera_from_config else ("camera",))
    unused = [o for o in task if o.lstrip("+~").split("=", 1)[0].split(".")[0].split("/")[0] in groups]
    if not unused:
        return []
    cam = "" if camera_from_config else "; capture.extra.camera=config replays with the run's camera model"
    return [f"capture=replay reads the images, the camera and the truth from the dataset: {', '.join(unused)} "
            f"change{'s' if len(unused) == 1 else ''} nothing here{cam}"]


class ReplayRig(CaptureRig):
    """A rig whose views come from a dataset folder.

    Args (as pipeline.build_rig passes them):
        capture_cfg: ``capture``: ``dataset`` (folder or name, required);
            ``extra.camera`` (``dataset`` | ``config``), ``extra.truth_height_mm``.
        camera: the run's camera model (used only with ``extra.camera: config``).
        obj, noise, seed: unused (the images already hold the scene and its noise).
    """

    chooses_poses = True  # any recorded view, in any order

    def __init__(self, capture_cfg, camera: CameraModel | None = None, obj=None, noise=None, seed: int = 0):
        name = capture_cfg.get("dataset")
        if not name:
            raise ConfigError("capture.dataset", "capture=replay needs a dataset: capture.dataset=<folder or name "
                                                 "under datasets/>")
        self.dataset = read_dataset(resolve_dataset(str(name)))
        ds = self.dataset
        extra = capture_cfg.get("extra") or {}
        which = str(extra.get("camera", "dataset"))
        if which == "dataset":
            self.camera_model = ds.camera
        elif which == "config":
            if camera is None or (camera.width, camera.height) != (ds.camera.width, ds.camera.height):
                size = "none" if camera is None else f"{camera.width}x{camera.height}"
                raise ConfigError("capture.extra.camera", f"the run's camera is {size}, the dataset's images are "
                                                          f"{ds.camera.width}x{ds.camera.height}")
            self.camera_model = camera
        else:
            raise ConfigError("capture.extra.camera", f"unknown {which!r} (dataset, config)")
        self.grasp_plane_z_mm = ds.grasp_plane_z_mm
        h = extra.get("truth_height_mm")
        self.truth = truth_object(ds, None if h is None else float(h))
        self.dataset_name = str(name)
        #: what the run says about the replay (Capture.into_context files them as notes)
        self.notes = _unused_overrides(camera_from_config=which == "config")
        self._has_true_poses = all(v.true_pose is not None for v in ds.views)
        self._rows = self._rows_at(capture_cfg.get("heights_mm"))  # the dataset positions a run may replay
        #: the heights of the views (in file order of their first row): n views are taken at each
        self.heights_mm = list(dict.fromkeys(height_key(ds.views[i].z_mm) for i in self._rows))
        self._index: list[int] = list(self._rows)

    def _rows_at(self, heights) -> list[int]:
        """The dataset positions at ``capture.heights_mm`` (every row when it is not set)."""
        ds = self.dataset
        if not heights:
            return list(range(len(ds)))
        have = list(dict.fromkeys(height_key(v.z_mm) for v in ds.views))
        missing = [float(z) for z in heights if height_key(z) not in have]
        if missing:
            raise ConfigError("capture.heights_mm", f"{', '.join(f'{z:g}' for z in missing)} mm: {ds.root} has views "
                                                    f"at {', '.join(f'{z:g}' for z in have)} mm only")
        want = {height_key(z) for z in heights}
        return [i for i, v in enumerate(ds.views) if height_key(v.z_mm) in want]

    def planned_poses(self, n: int) -> list[Pose]:
        rows, n = self._rows, int(n)
        N = len(rows)
        if len(self.heights_mm) == 1:  # one height: the dataset's own order, as every dataset had
            if n > N:  # the run asks for more views than were recorded: replay them all (the result says so)
                # the run's note says it on screen (capture: "n=... asked, ... available"): run.log keeps the detail
                log.info("replay: n=%d, but %s has %d views: replaying all %d", n, self.dataset.root, N, N)
                n = N
            self._index = [rows[k] for k in subset_indices(N, n)]
            if n < N:
                log.info("replay: %d of %d views, dataset positions %s", n, N, self._index)
            return [self._pose(i) for i in self._index]
        picked = subset_per_height([self.dataset.views[i].z_mm for i in rows], n)
        self._index = [rows[k] for k in picked]
        if len(self._index) < N:
            log.info("replay: n=%d at each of %d heights (%s mm): %d of %d views, dataset positions %s", n,
                     len(self.heights_mm), ", ".join(f"{z:g}" for z in self.heights_mm), len(self._index), N,
                     self._index)
        return [self._pose(i) for i in self._index]

    def _pose(self, i: int) -> Pose:
        v = self.dataset.views[i]
        return Pose(v.x_mm, v.y_mm, v.z_mm, v.yaw_deg)

    def capture(self, view: int, pose: Pose) -> Frame:
        if not 0 <= view < len(self._index):
            raise DeviceError(f"replay: no view {view} planned (planned_poses gave {len(self._index)})")
        i = self._index[view]
        recorded = self._pose(i)
        if pose != recorded:
            raise DeviceError(f"replay: view {view} was recorded at {recorded}, cannot take it from {pose}")
        return Frame(view, self.dataset.load_image(i), recorded, background=self.dataset.load_background(i))

    def true_pose(self, view: int, pose: Pose) -> Pose | None:
        """Where the camera really was for ``view`` (the dataset's true-pose columns, when every
        recorded view has them)."""
        if not self._has_true_poses:
            return None
        return Pose(*self.dataset.views[self._index[view]].true_pose)

    def dataset_view_id(self, view: int) -> int:
        """The dataset's view id of the run's view ``view``."""
        return self.dataset.views[self._index[view]].view
