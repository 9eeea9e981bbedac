"""Structured configs (dataclasses) for every Hydra config group, and their checks.

The dataclasses are the schema: Hydra refuses a misspelt key or a wrong type with
the key's name before a run starts.  ``validate`` adds the checks a type cannot
express (n >= 3, k2 >= 0, the object inside the camera circle, ...), each raising
``ConfigError`` with the dotted key.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

import numpy as np
from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf
from omegaconf.errors import InterpolationResolutionError, MissingMandatoryValue

from softgrasp.errors import ConfigError

__all__ = ["Config", "register_configs", "validate"]


@dataclass
class PoseConfig:
    x_mm: float = 0.0
    y_mm: float = 0.0
    yaw_deg: float = 0.0


@dataclass
class ObjectConfig:
    name: str = MISSING
    kind: str = "polygon"  # polygon | circle | ellipse | half_disk
    vertices_mm: Optional[List[Any]] = None  # [[x, y], ...] mm; checked by softgrasp.objects
    radius_mm: Optional[float] = None
    axes_mm: Optional[List[float]] = None  # ellipse semi-axes (a along local x, b along y)
    height_mm: float = 138.0
    pose: PoseConfig = field(default_factory=PoseConfig)
    color_bgr: List[int] = field(default_factory=lambda: [40, 40, 200])


@dataclass
class CameraConfig:
    """The unified (Mei) model; ``file`` (a calibration YAML) overrides the numbers."""

    name: str = "paper_omni"
    file: Optional[str] = None
    image_size: List[int] = field(default_factory=lambda: [640, 480])
    fx: float = 66.5
    fy: float = 66.5
    cx: float = 319.5
    cy: float = 239.5
    skew: float = 0.0
    D: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    xi: float = 0.95
    tilt_rpy_deg: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    max_elevation_deg: float = 45.0
    min_depression_deg: float = 80.0


@dataclass
class PathConfig:
    """The camera path: n poses on a circle at the grasp-plane height."""

    radius_mm: float = 200.0
    center_mm: List[float] = field(default_factory=lambda: [0.0, 0.0])
    arc_deg: float = 360.0  # a full circle spaces the n views by 360/n; a partial arc includes both ends
    start_deg: float = -90.0  # polar angle (CCW from +x) of the first camera position
    yaw_mode: str = "face_center"  # face_center | fixed
    fixed_yaw_deg: float = 0.0


@dataclass
class CaptureConfig:
    """Where the views come from; ``_target_`` names the rig class (see softgrasp/hardware)."""

    _target_: str = "softgrasp.hardware.sim.rig.SimRig"
    name: str = "sim"
    path: PathConfig = field(default_factory=PathConfig)
    grasp_plane_z_mm: float = 69.0
    supersample: bool = True
    dataset: Optional[str] = None
    retries: int = 2
    timeout_ms: int = 1000
    extra: Dict[str, Any] = field(default_factory=dict)  # a lab backend's own options


@dataclass
class NoiseConfig:
    """Noise injected by the simulator; each term can also be set alone (noise.pixel_sigma=3)."""

    name: str = "none"
    pixel_sigma: float = 0.0  # Gaussian pixel noise, 8-bit levels
    blur_sigma_px: float = 0.0  # Gaussian optical blur
    salt_pepper: float = 0.0  # fraction of pixels set to 0 or 255
    pose_xy_mm: float = 0.0  # σ of the arm's position error per view
    pose_z_mm: float = 0.0
    pose_yaw_deg: float = 0.0  # σ of the arm's yaw error per view
    calib_center_px: float = 0.0  # σ of the error of the calibrated image centre (per run)
    calib_xi: float = 0.0  # σ of the error of the calibrated ξ (per run)


@dataclass
class SegmentConfig:
    red_threshold: float = 40.0  # R - (G+B)/2 above this (8-bit levels) is object
    open_px: int = 1  # morphological opening radius (salt removal)
    close_px: int = 1  # closing radius (pepper removal)
    min_area_px: int = 30  # connected components smaller than this are noise


@dataclass
class ScanConfig:
    method: str = "coverage"  # coverage | crossing | binary (the paper's first pixel inside)
    samples: int = 4096  # points on the scan curve (0.09° apart)
    window_px: float = 1.6  # half-width over which coverage is integrated (the edge spreads ±1.5 px)
    level_px: List[float] = field(default_factory=lambda: [1.6, 3.0])  # where object/background colours are read
    merge_gap_deg: float = 1.0  # arcs closer than this are one (pepper noise inside the object)
    min_arc_deg: float = 0.5  # arcs narrower than this are noise


@dataclass
class EdgeFilterConfig:
    tol_mm: float = 0.3  # a silhouette line "passes through" a vertex within this distance
    min_lines: int = 3  # a fake vertex is touched by 2 lines; a corner by many
    min_span_deg: float = 35.0  # the lines through a real corner turn by its exterior angle
    min_turn_deg: float = 15.0  # ... and so does the hull there (a smooth curve: ~2°)


@dataclass
class PerceptionConfig:
    name: str = "camera"
    oracle: bool = False  # skip capture..edge-filter: use the exact cross-section, true corners real
    segment: SegmentConfig = field(default_factory=SegmentConfig)
    scan: ScanConfig = field(default_factory=ScanConfig)
    edges: EdgeFilterConfig = field(default_factory=EdgeFilterConfig)


@dataclass
class GraspConfig:
    normalize: bool = True  # divide d by the radius of the hull's smallest enclosing circle
    grid: int = 3600  # line directions over [0, 180°) besides the exact vertex directions
    vertex_capture_mm: float = 0.0  # a contact this close to a real vertex holds the vertex


@dataclass
class ExecuteConfig:
    """How the grasp is carried out; the physics keys are used by backend=mujoco only."""

    name: str = "dryrun"
    backend: str = "dryrun"  # dryrun | mujoco
    open_margin_mm: float = 15.0
    tip_radius_mm: float = 9.0
    clearance_mm: float = 30.0  # height above the object's top for the approach
    friction: float = 1.0  # μ_f between fingertip and object
    grip_force_n: float = 15.0
    solref_timeconst_s: float = 0.01  # tip softness; must be >= 2 timesteps (docs/physics.md)
    solref_dampratio: float = 1.0
    condim: int = 4  # 4: torsional friction of a soft contact; 6 adds rolling
    impratio: float = 10.0  # suppresses creep of elliptic cones
    cone: str = "elliptic"
    noslip_iterations: int = 10
    timestep_s: float = 0.002
    torsional_patch_radius_mm: float = 4.0
    table_friction: float = 0.5
    density_kg_m3: float = 500.0
    lift_mm: float = 50.0
    hold_s: float = 1.0
    max_aperture_mm: float = 150.0
    finger_length_mm: float = 120.0
    max_slip_mm: float = 5.0
    max_rotation_deg: float = 10.0
    record_trace: bool = True  # log the simulation to run.rrd on the sim_time timeline
    reject_colliding: bool = False  # a hand/object or hand/table touch before closing fails the grasp
    extra: Dict[str, Any] = field(default_factory=dict)


@dataclass
class RecordingConfig:
    enabled: bool = True
    images: bool = True  # log every view's image and mask (the largest part of run.rrd)
    plots: bool = True  # write plots/*.png (a quarter of a warm run's time: turn off in big sweeps)


@dataclass
class MetricsConfig:
    corner_tol_mm: float = 1.0  # a hull vertex within this of a true corner is that corner


@dataclass
class Config:
    k1: float = 1.0
    k2: float = 0.01
    n: int = 36
    seed: int = 0
    object: ObjectConfig = field(default_factory=ObjectConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    capture: CaptureConfig = field(default_factory=CaptureConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    execute: ExecuteConfig = field(default_factory=ExecuteConfig)
    recording: RecordingConfig = field(default_factory=RecordingConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)


def register_configs() -> None:
    """Store the schema so ``conf/config.yaml`` can extend it (defaults: base_config)."""
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=Config)


def _finite(cfg, key: str, lo: float | None = None, strict: bool = False) -> float:
    node = cfg
    for part in key.split("."):
        node = node[part]
    try:
        v = float(node)
    except (TypeError, ValueError):
        raise ConfigError(key, f"must be a number, got {node!r}") from None
    if not np.isfinite(v):
        raise ConfigError(key, f"must be finite, got {v}")
    if lo is not None and (v <= lo if strict else v < lo):
        raise ConfigError(key, f"must be {'>' if strict else '>='} {lo}, got {v:g}")
    return v


def _resolve_all(cfg) -> None:
    """Resolve every interpolation once, so a bad one (``k1=${nosuch}``) is a ConfigError naming
    its key here, not an omegaconf error wherever the value is first read."""
    try:
        OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
    except (InterpolationResolutionError, MissingMandatoryValue) as e:
        key = str(getattr(e, "full_key", "") or "config")
        what = "has no value (???)" if isinstance(e, MissingMandatoryValue) else "cannot be resolved"
        raise ConfigError(key, f"{what}: {str(e).splitlines()[0]}") from None


def _missing_keys(schema, node, prefix: str = "") -> list[str]:
    """Keys of the schema that ``node`` lacks (an override ``~key`` deletes one)."""
    out = []
    if not isinstance(schema, dict):
        return out
    for k, v in schema.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if not isinstance(node, dict) or k not in node:
            out.append(key)
        elif isinstance(v, dict) and v and not key.endswith("extra"):
            out += _missing_keys(v, node[k], key)
    return out


def _numbers(cfg, key: str, count: int, lo: float | None = None, hi: float | None = None,
             integer: bool = False) -> list[float]:
    """A list of ``count`` finite numbers (integers if asked) in [lo, hi]."""
    node = cfg
    for part in key.split("."):
        node = node[part]
    vals = list(node) if node is not None and not isinstance(node, (str, bytes, int, float)) else None
    what = f"{count} {'integers' if integer else 'numbers'}"
    if vals is None or len(vals) != count:
        raise ConfigError(key, f"need a list of {what}, got {node!r}")
    out = []
    for v in vals:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(float(v)) \
                or (integer and float(v) != int(v)):
            raise ConfigError(key, f"need a list of {what}, got {list(vals)!r}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise ConfigError(key, f"each must lie in [{lo:g}, {hi:g}], got {list(vals)!r}")
        out.append(float(v))
    return out


def _check_camera(cfg) -> None:
    """The camera numbers: image size, D, tilt, and a scan curve that lies inside the image."""
    c = cfg.camera
    if c.get("file"):
        return  # read and checked by softgrasp.camera.calibration.read_camera_file
    w, h = (int(v) for v in _numbers(cfg, "camera.image_size", 2, 16, 20000, integer=True))
    _numbers(cfg, "camera.D", 4)
    _numbers(cfg, "camera.tilt_rpy_deg", 3, -180, 180)
    for key in ("fx", "fy"):
        _finite(cfg, f"camera.{key}", 0.0, strict=True)
    for key in ("cx", "cy", "skew", "xi", "max_elevation_deg", "min_depression_deg"):
        _finite(cfg, f"camera.{key}")
    from softgrasp.camera.model import CameraModel

    cam = CameraModel(width=w, height=h, fx=float(c.fx), fy=float(c.fy), cx=float(c.cx), cy=float(c.cy),
                      skew=float(c.skew), dist=tuple(float(x) for x in c.D), xi=float(c.xi),
                      tilt_rpy_deg=tuple(float(x) for x in c.tilt_rpy_deg))
    try:
        cam.validate()
    except ValueError as e:
        raise ConfigError(str(e).split(":")[0], str(e).split(":", 1)[-1].strip()) from None
    with np.errstate(all="ignore"):
        pts = cam.scan_curve(np.linspace(0.0, 2 * np.pi, 360, endpoint=False))
    if not np.all(np.isfinite(pts)) or pts[:, 0].min() < 0 or pts[:, 1].min() < 0 \
            or pts[:, 0].max() > w - 1 or pts[:, 1].max() > h - 1:
        raise ConfigError("camera", f"the grasp plane's image curve leaves the {w}x{h} image with these "
                                    "intrinsics (fx, fy, cx, cy, skew, D, xi, tilt)")


def validate(cfg) -> None:
    """Check what types cannot; raise ConfigError naming the key."""
    _resolve_all(cfg)
    from omegaconf import OmegaConf as _OC

    missing = _missing_keys(_OC.to_container(_OC.structured(Config)), _OC.to_container(cfg))
    if missing:
        raise ConfigError(missing[0], "is missing (deleted by an override '~key'?); every key of the schema "
                                      "needs a value")
    if int(cfg.n) < 3:
        raise ConfigError("n", f"need at least 3 views for a bounded visual hull, got n={cfg.n}")
    if int(cfg.n) > 3600:
        raise ConfigError("n", f"at most 3600 views, got n={cfg.n}")
    k1 = _finite(cfg, "k1", 0.0)
    k2 = _finite(cfg, "k2", 0.0)
    if k1 == 0 and k2 == 0:
        raise ConfigError("k1", "k1 and k2 are both 0: the criterion J would be constant")
    if int(cfg.grasp.grid) < 36:
        raise ConfigError("grasp.grid", f"need at least 36 directions, got {cfg.grasp.grid}")
    _finite(cfg, "grasp.vertex_capture_mm", 0.0)
    for key in ("pixel_sigma", "blur_sigma_px", "salt_pepper", "pose_xy_mm", "pose_z_mm",
                "pose_yaw_deg", "calib_center_px", "calib_xi"):
        _finite(cfg, f"noise.{key}", 0.0)
    if float(cfg.noise.salt_pepper) > 0.5:
        raise ConfigError("noise.salt_pepper", "is a fraction of pixels, at most 0.5")
    p = cfg.perception
    if p.scan.method not in ("coverage", "crossing", "binary"):
        raise ConfigError("perception.scan.method", f"unknown {p.scan.method!r} (coverage, crossing, binary)")
    if int(p.scan.samples) < 360:
        raise ConfigError("perception.scan.samples", f"need at least 360, got {p.scan.samples}")
    _finite(cfg, "perception.edges.tol_mm", 0.0, strict=True)
    if int(p.edges.min_lines) < 2:
        raise ConfigError("perception.edges.min_lines", "must be >= 2 (every hull vertex has 2 lines)")
    path = cfg.capture.path
    _finite(cfg, "capture.path.radius_mm", 0.0, strict=True)
    arc = _finite(cfg, "capture.path.arc_deg", 0.0, strict=True)
    if arc > 360:
        raise ConfigError("capture.path.arc_deg", f"at most 360, got {arc:g}")
    if path.yaw_mode not in ("face_center", "fixed"):
        raise ConfigError("capture.path.yaw_mode", f"unknown {path.yaw_mode!r} (face_center, fixed)")
    if int(cfg.capture.retries) < 0:
        raise ConfigError("capture.retries", "must be >= 0")
    if int(cfg.capture.timeout_ms) <= 0:
        raise ConfigError("capture.timeout_ms", f"must be > 0 (a frame's read timeout, ms), got {cfg.capture.timeout_ms}")
    for key in ("open_margin_mm", "tip_radius_mm", "clearance_mm"):
        _finite(cfg, f"execute.{key}", 0.0)
    _finite(cfg, "execute.friction", 0.0, strict=True)
    _finite(cfg, "execute.grip_force_n", 0.0, strict=True)
    if cfg.execute.backend not in ("dryrun", "mujoco"):
        raise ConfigError("execute.backend", f"unknown {cfg.execute.backend!r} (dryrun, mujoco)")
    # list-valued keys (a typed List accepts nested lists) and the scan's reach, whose absurd
    # values used to surface as TypeErrors, overflows or a scan that never ends
    _numbers(cfg, "object.color_bgr", 3, 0, 255, integer=True)
    _numbers(cfg, "capture.path.center_mm", 2)
    _finite(cfg, "perception.scan.window_px", 0.0, strict=True)
    if float(p.scan.window_px) > 20:
        raise ConfigError("perception.scan.window_px", f"at most 20 px, got {float(p.scan.window_px):g}")
    lv = _numbers(cfg, "perception.scan.level_px", 2, 0, 30)
    if not lv[0] < lv[1]:
        raise ConfigError("perception.scan.level_px", f"need [near, far] with near < far, got {lv}")
    _finite(cfg, "perception.scan.merge_gap_deg", 0.0)
    _finite(cfg, "perception.scan.min_arc_deg", 0.0)
    if int(p.scan.samples) > 1 << 16:
        raise ConfigError("perception.scan.samples", f"at most {1 << 16}, got {p.scan.samples}")
    _check_camera(cfg)
