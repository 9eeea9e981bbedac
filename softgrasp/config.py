"""The root config's schema (dataclasses in Hydra's ConfigStore) and the checks of its own keys.

The stages' schemas live beside their code (``softgrasp.stages.*``, registered with
``softgrasp.stages.base.register``) and are stored here by :func:`register_configs`, so that
``conf/<group>/<option>.yaml`` extends them: Hydra refuses a misspelt key or a wrong type with
the key's name before a run starts.  ``validate`` adds the checks a type cannot express for
the root's own keys (n >= 3, the camera's image curve inside the image, ...), each raising
``ConfigError`` with the dotted key; a stage checks its own keys when it is built.
"""

from __future__ import annotations

import functools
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
    kind: str = "polygon"  # polygon | circle | ellipse | half_disk | frustum | cone | bottle (softgrasp/solids.py)
    vertices_mm: Optional[List[Any]] = None  # [[x, y], ...] mm; checked by softgrasp.objects
    radius_mm: Optional[float] = None
    axes_mm: Optional[List[float]] = None  # ellipse semi-axes (a along local x, b along y)
    top_scale: Optional[float] = None  # frustum: the top's size over the base's (0 a point, 1 a prism)
    profile_mm: Optional[List[Any]] = None  # bottle: [[z, r], ...] mm, radius linear in z between knots
    file: Optional[str] = None  # mesh: a convex OBJ file (mm, z up), a path or a shipped name (softgrasp/meshes)
    height_mm: float = 138.0
    pose: PoseConfig = field(default_factory=PoseConfig)
    color_bgr: List[int] = field(default_factory=lambda: [40, 40, 200])
    texture: Optional[str] = None  # capture=mujoco: wood | checker | print painted over color_bgr
    specular: float = 0.3  # capture=mujoco: strength of the object's highlights, 0..1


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
class WorldConfig:
    """``capture.world``: the scene a simulated capture renders.  ``capture=sim`` paints ``wall``
    (plain or stripes); the rest is ``capture=mujoco``'s (softgrasp/hardware/mujoco/rig.py)."""

    wall: str = "plain"  # plain | stripes | checker (checker: capture=mujoco only)
    wall_bgr: List[int] = field(default_factory=lambda: [150, 165, 175])
    shadows: bool = True  # the key light casts shadows
    clutter: int = 0  # boxes and cylinders on the table outside the camera circle
    hand_in_view: bool = True  # the hand, its fingers and the arm's last link are rendered
    face_px: int = 384  # texels across each cube face's 90°
    band_deg: float = 12.0  # height of the finely rendered band about the horizon
    band_px_per_deg: float = 20.0  # texels per degree in that band
    rays_per_px: int = 16  # rays averaged per output pixel
    offsamples: int = 8  # MuJoCo's multisampling


@dataclass
class StopConfig:
    """``capture.stop``: when ``capture.policy=nbv`` stops taking views (softgrasp/stages/nbv.py)."""

    j_tol: float = 0.01  # the chosen line's J-regret bound (the largest over the bound shapes) must be below this
    theta_tol_deg: float = 2.0  # ... and its angle to their optima below this (waived when J is flat within j_tol)
    #: stop, not settled, when the best candidate scores below this (mm): no view left can cut the hull near the
    #: contacts or an undecided corner by more than it, so more views would not move the decision (0: never)
    min_score_mm: float = 0.05


@dataclass
class NbvConfig:
    """``capture.nbv``: the next-best-view capture's own keys."""

    initial_views: int = 4  # spread evenly over the candidates before the first choice (3 or more)


#: the most threads the simulator renders views ahead on (each holds a whole image in flight)
RENDER_THREADS_MAX = 16

#: the most frames of the empty scene a background pass combines at each pose
BACKGROUND_FRAMES_MAX = 64

#: what ``capture.policy`` may be
CAPTURE_POLICIES = ("uniform", "nbv")


@dataclass
class CaptureConfig:
    """Where the views come from; ``_target_`` names the rig class (see softgrasp/hardware)."""

    _target_: str = "softgrasp.hardware.sim.rig.SimRig"
    name: str = "sim"
    path: PathConfig = field(default_factory=PathConfig)
    grasp_plane_z_mm: float = 69.0
    # views at several heights (camera centre, world mm), n on each: one slice of the object each
    # (docs/method.md "Slices"); null: grasp_plane_z_mm alone
    heights_mm: Optional[List[float]] = None
    supersample: bool = True
    # which pixels of the scan band the simulator integrates with 16 rays: edges (those near the object's
    # bearings or a colour edge of the room; issue 17) | all (every band pixel, the renderer before it)
    band_rays: str = "edges"
    backgrounds: bool = False  # the simulator also renders the empty scene at each pose (Frame.background)
    # frames of the empty scene taken at each pose, combined by their per-pixel median (the background
    # pass's own sensor noise averages down; docs/hardware.md): the simulators and capture=opencv's live pass
    background_frames: int = 1
    # frames taken at each view, combined by their per-pixel median (the view's own sensor noise averages
    # down, as a still camera's frames do; docs/hardware.md): the simulators and capture=opencv's live camera
    view_frames: int = 1
    # the simulator renders the planned whole views ahead on this many threads (0: auto, the machine's cores
    # up to 4 for whole images, 1 for the band's crop, which sweeps already spread over the cores)
    render_threads: int = 0
    dataset: Optional[str] = None
    retries: int = 2
    timeout_ms: int = 1000
    extra: Dict[str, Any] = field(default_factory=dict)  # a lab backend's own options
    world: WorldConfig = field(default_factory=WorldConfig)  # the simulated scene (walls, ...; render resolution)
    # uniform: the n planned poses in order (the paper); nbv: a few spread views, then each next one
    # chosen among the n candidates where it can still move the grasp, until the grasp is settled
    policy: str = "uniform"
    max_views: Optional[int] = None  # nbv: at most this many views (null: n, every candidate)
    stop: StopConfig = field(default_factory=StopConfig)
    nbv: NbvConfig = field(default_factory=NbvConfig)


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
    draw: str = "rows"  # image noise from streams addressed by pixel (rows: a crop draws its own) or image (before 17)


@dataclass
class RecordingConfig:
    enabled: bool = True
    images: bool = True  # log every view's image and mask (the largest part of run.rrd)
    plots: bool = True  # write plots/*.png (a quarter of a warm run's time: turn off in big sweeps)


@dataclass
class PipelineConfig:
    """The stages of a run, in order: config keys naming stage nodes (or inline ``{_target_: ...}``)."""

    name: str = "camera"
    stages: List[Any] = field(default_factory=lambda: list(STAGE_KEYS))
    # auto: the view stages read only the crop around the scan band (the simulator renders only it)
    # when nothing records the whole image and every view stage can (softgrasp/stages/band.py); whole: never
    band: str = "auto"


#: the stage nodes of the root config, each chosen from its config group (conf/<key>/)
STAGE_KEYS = ("capture", "segment", "scan", "cones", "hull", "checks", "edges", "grasp", "execute", "metrics")


@dataclass
class Config:
    k1: float = 1.0  # weight of the contact distance d in J (grasp.k1 follows it)
    k2: float = 0.01  # weight of the contact angle α [deg] in J (grasp.k2 follows it)
    n: int = 36  # views to take
    seed: int = 0
    object: ObjectConfig = field(default_factory=ObjectConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    capture: CaptureConfig = field(default_factory=CaptureConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    # stage nodes: typed by the schema of the option each group's YAML extends
    segment: Any = MISSING
    scan: Any = MISSING
    cones: Any = MISSING
    hull: Any = MISSING
    checks: Any = MISSING
    edges: Any = MISSING
    grasp: Any = MISSING
    execute: Any = MISSING
    metrics: Any = MISSING
    oracle: Any = MISSING
    recording: RecordingConfig = field(default_factory=RecordingConfig)


#: the modules whose stage classes register a schema (imported by register_configs)
_STAGE_MODULES = ("softgrasp.stages.segment", "softgrasp.stages.scan", "softgrasp.stages.cones",
                  "softgrasp.stages.hull", "softgrasp.stages.checks", "softgrasp.stages.edge_filter",
                  "softgrasp.stages.grasp_score",
                  "softgrasp.stages.execute.dryrun", "softgrasp.stages.execute.mujoco",
                  "softgrasp.stages.evaluate", "softgrasp.stages.oracle")


def command_line_overrides() -> list[str]:
    """The overrides Hydra composed this run with (the command line, a sweep's job), as typed; [] for a
    run from Python, which has none."""
    try:
        from hydra.core.hydra_config import HydraConfig

        return [str(o) for o in HydraConfig.get().overrides.task]
    except Exception:  # noqa: BLE001 - no Hydra run (run_pipeline from Python): nothing to say
        return []


def moved_key_notes(cfg, overrides: list[str]) -> list[str]:
    """Notes for overrides whose meaning changed under them.  ``scan.row_window_px`` set on the command line
    of a ``segment=background`` run: since 2026-12-24 it sums only the rows read without a background (the
    white prism's old recipe ``scan.row_window_px=1.0`` would otherwise change nothing without a word)."""
    given = [o for o in overrides if o.lstrip("+~").split("=", 1)[0] == "scan.row_window_px"]
    segment = str(OmegaConf.select(cfg, "segment._target_", default="") or "")
    if not given or not segment.endswith("BackgroundSegment"):
        return []
    return [f"{given[0]}: since 2026-12-24 that window sums only the rows read without a background (segment="
            "redness, color: 1.0 by default); with segment=background the same window is "
            "scan.background_row_window_px (1.0 by default on the rows whose object and background are close in hue: "
            "scan.background_row_window_contrast; null there gives every such row)"]


def register_configs() -> None:
    """Store the root schema (``base_config``) and every stage's (``<group>/<option>_schema``)."""
    import importlib

    for mod in _STAGE_MODULES:
        importlib.import_module(mod)
    from softgrasp.stages.base import SCHEMAS

    cs = ConfigStore.instance()
    cs.store(name="base_config", node=Config)
    for group, option, schema in SCHEMAS:
        cs.store(group=group, name=f"{option}_schema", node=schema)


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


@functools.lru_cache(maxsize=1)
def _schema_tree() -> dict:
    """The root schema's keys as nested dicts (the stage nodes, typed by their options, left out):
    built once (``OmegaConf.structured`` of the schema is 20-30 ms, every run); only read."""
    from omegaconf import OmegaConf as _OC

    return {k: v for k, v in _OC.to_container(_OC.structured(Config)).items() if v != "???"}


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


def _check_heights(cfg) -> None:
    """``capture.heights_mm``: null, or 1..HEIGHTS_MAX distinct finite heights; n views on each."""
    hs = cfg.capture.get("heights_mm")
    if hs is None:
        return
    vals = list(hs) if not isinstance(hs, (str, bytes, int, float)) else None
    if not vals or len(vals) > HEIGHTS_MAX:
        raise ConfigError("capture.heights_mm", f"need null or a list of 1 to {HEIGHTS_MAX} heights in mm, got {hs!r}")
    _numbers(cfg, "capture.heights_mm", len(vals), 0.0, OBJECT_HEIGHT_MAX_MM)
    z = sorted(float(v) for v in vals)
    if any(b - a < 1e-3 for a, b in zip(z, z[1:])):
        raise ConfigError("capture.heights_mm", f"the heights must differ (by 0.001 mm at least), got {list(vals)!r}")
    if int(cfg.n) * len(vals) > N_MAX:
        raise ConfigError("capture.heights_mm", f"{len(vals)} heights x n={cfg.n} views is more than {N_MAX} views")


def _check_band(cfg) -> None:
    """``pipeline.band``, ``capture.band_rays``, ``capture.render_threads``, ``capture.background_frames``,
    ``capture.view_frames`` and ``noise.draw``: one of their options."""
    from softgrasp.stages.band import BAND_MODES

    mode = str(cfg.pipeline.get("band", "auto"))
    if mode not in BAND_MODES:
        raise ConfigError("pipeline.band", f"unknown {mode!r} ({', '.join(BAND_MODES)})")
    rays = str(cfg.capture.get("band_rays", "edges"))
    if rays not in ("edges", "all"):
        raise ConfigError("capture.band_rays", f"unknown {rays!r} (edges, all)")
    for key, what in (("background_frames", "frames of the empty scene at each pose"),
                      ("view_frames", "frames taken at each view")):
        frames = cfg.capture.get(key, 1)
        if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= BACKGROUND_FRAMES_MAX:
            raise ConfigError(f"capture.{key}", f"must be a whole number in [1, {BACKGROUND_FRAMES_MAX}] "
                                                f"({what}), got {frames!r}")
    threads = int(cfg.capture.get("render_threads", 0))
    if not 0 <= threads <= RENDER_THREADS_MAX:
        raise ConfigError("capture.render_threads", f"must lie in [0, {RENDER_THREADS_MAX}] (0: auto), got {threads}")
    draw = str(cfg.noise.get("draw", "rows"))
    if draw not in ("rows", "image"):
        raise ConfigError("noise.draw", f"unknown {draw!r} (rows: streams addressed by pixel; image: the "
                                        "whole image's draw in order, before issue 17)")


def _check_policy(cfg) -> None:
    """``capture.policy`` and, for nbv, its keys: initial_views <= max_views <= n, tolerances >= 0."""
    c = cfg.capture
    policy = str(c.get("policy", "uniform"))
    if policy not in CAPTURE_POLICIES:
        raise ConfigError("capture.policy", f"unknown {policy!r} ({', '.join(CAPTURE_POLICIES)})")
    if policy == "uniform":  # the nbv keys are not read
        return
    n = int(cfg.n)
    k0 = int(c.nbv.initial_views)
    if not 3 <= k0 <= n:
        raise ConfigError("capture.nbv.initial_views", f"must lie in [3, n={n}] (a bounded hull needs 3 views), got {k0}")
    mv = c.get("max_views")
    if mv is not None:
        mv = int(mv)
        if mv < k0:
            raise ConfigError("capture.max_views", f"must be >= capture.nbv.initial_views ({k0}), got {mv}")
        if mv > n:
            raise ConfigError("capture.max_views", f"must be <= n={n} (the candidate poses are the n of the circle), "
                                                   f"got {mv}")
    _finite(cfg, "capture.stop.j_tol", 0.0)
    _finite(cfg, "capture.stop.min_score_mm", 0.0)
    _in_range(cfg, "capture.stop.theta_tol_deg", 0.0, 90.0, "an angle between closing lines is at most 90°")
    if c.get("heights_mm") and len(c.heights_mm) > 1:
        raise ConfigError("capture.policy", "nbv chooses views at one height; with several capture.heights_mm use "
                                            "policy=uniform (not built: a view's worth across slices)")


# ------------------------------------------------------------------ limits
# Bounds of the root's cost-bearing keys, each derived from what the key costs (README "Limits").
#: seeds: numpy's SeedSequence takes integers >= 0; 2**32 of them cover any sweep and stay exact
#: in every table column (int64) and in JSON
SEED_MAX = 2**32 - 1
#: views: the hull gains nothing past a view every 0.1° (the bearings' own noise, ~0.02°, is
#: already below the spacing of 36 views); each view costs a render (~0.4 s) and its logging
N_MAX = 3600
#: heights a capture may take views at (capture.heights_mm): each is a slice, a hull and a grasp score
HEIGHTS_MAX = 32
#: pixels a side: an image larger than 8192 px a side is beyond any omnidirectional camera and
#: beyond what OpenCV's remap (the scan) and the GL renderers take
IMAGE_SIDE_MAX = 8192
#: pixels a view: ~25 MP (a 6000x4000 sensor): a view's float copies (BGR, score, mask, the
#: renderer's cached rays at 24 bytes a pixel) then stay under ~1 GB
IMAGE_PIXELS_MAX = 25_000_000
#: pixels a simulated run renders (n x width x height): the renderer does ~2 MP a second on one
#: core here (0.4 s for a 640x480 view, 1.3 s for 1920x1440), so 1.2e8 is about a minute; a
#: dataset or a real camera is not rendered and has no such bound
RENDER_PIXELS_MAX = 120_000_000
#: how far (degrees) a ray of the camera's field may turn when projected and lifted back: the
#: distortion must be invertible where the camera sees (1e-4° is ~1e-4 px on the paper camera)
ROUND_TRIP_DEG = 1e-4
#: a frame's read timeout (ms) and the reads of a view: a device silent for a minute is not
#: coming back, and a view waits at most (retries + 1) x timeout_ms
TIMEOUT_MS_MAX = 60_000
RETRIES_MAX = 10
#: object height (mm): the hand hovers over the object's top and descends to the grasp plane in
#: a fixed 0.6 s (min-jerk, peak speed 1.875 x distance / 0.6 s: 3 m/s for 1 m), and the
#: simulated arm reaches 800 mm high
OBJECT_HEIGHT_MAX_MM = 1000.0


def _in_range(cfg, key: str, lo: float, hi: float, why: str, lo_open: bool = False) -> float:
    """A finite number in [lo, hi] (lo excluded with ``lo_open``); ConfigError naming key, value, range."""
    v = _finite(cfg, key)
    if (v <= lo if lo_open else v < lo) or v > hi:
        raise ConfigError(key, f"must lie in {'(' if lo_open else '['}{lo:g}, {hi:g}], got {v:g} ({why})")
    return v


def _simulated(cfg) -> bool:
    """The capture renders the scene (capture=sim, capture=mujoco or a subclass of their rig)."""
    target = str(cfg.capture.get("_target_") or "")
    if target in ("softgrasp.hardware.sim.rig.SimRig", "softgrasp.hardware.mujoco.rig.MujocoRig"):
        return True
    try:
        from hydra.utils import get_class

        from softgrasp.hardware.sim.rig import SimRig

        return issubclass(get_class(target), SimRig)
    except Exception:  # noqa: BLE001 - a target that does not import is refused when the rig is built
        return False


def _check_noise(cfg) -> None:
    """Bounds of the noise terms, past which a term only costs (blur) or means nothing more."""
    w, h = _numbers(cfg, "camera.image_size", 2, 16, IMAGE_SIDE_MAX, integer=True) if not cfg.camera.get("file") \
        else (IMAGE_SIDE_MAX, IMAGE_SIDE_MAX)
    # OpenCV's Gaussian kernel on a float image spans 8σ + 1 px (and the border it pads is
    # half that on each side): a kernel wider than the image only averages it to one colour,
    # at a cost growing with σ (σ = 1e6 asked for terabytes)
    _in_range(cfg, "noise.blur_sigma_px", 0.0, (min(w, h) - 1) / 8.0,
              f"OpenCV's kernel spans 8σ+1 px and must fit the {int(w)}x{int(h)} image")
    _in_range(cfg, "noise.pixel_sigma", 0.0, 255.0, "8-bit levels: past 255 every pixel is clipped to 0 or 255")
    _in_range(cfg, "noise.pose_yaw_deg", 0.0, 180.0, "a yaw error of σ 180° is already a random heading")
    r = _finite(cfg, "capture.path.radius_mm", 0.0, strict=True)
    for key in ("pose_xy_mm", "pose_z_mm"):
        _in_range(cfg, f"noise.{key}", 0.0, r, "an arm error as large as the camera circle's radius "
                  "(capture.path.radius_mm) leaves nothing to measure")
    _in_range(cfg, "noise.calib_center_px", 0.0, min(w, h) / 4.0, "a calibrated centre that far off moves "
              "the scan curve out of the image")
    _in_range(cfg, "noise.calib_xi", 0.0, 0.5, "ξ of a real omnidirectional camera lies in (0, 1.5]: an error "
              "of σ 0.5 spans that range")


def _check_camera(cfg) -> None:
    """The camera numbers: image size, D, tilt, and a scan curve that lies inside the image."""
    c = cfg.camera
    if c.get("file"):
        return  # read and checked by softgrasp.camera.files.read_camera_file
    w, h = (int(v) for v in _numbers(cfg, "camera.image_size", 2, 16, IMAGE_SIDE_MAX, integer=True))
    if w * h > IMAGE_PIXELS_MAX:
        raise ConfigError("camera.image_size", f"{w}x{h} is {w * h / 1e6:.1f} MP, above the {IMAGE_PIXELS_MAX / 1e6:g} MP "
                                               "a view may have (its float copies would pass ~1 GB)")
    if _simulated(cfg) and int(cfg.n) * w * h > RENDER_PIXELS_MAX:
        raise ConfigError("camera.image_size", f"n={int(cfg.n)} simulated views of {w}x{h} are "
                                               f"{int(cfg.n) * w * h / 1e6:.0f} MP to render, above the "
                                               f"{RENDER_PIXELS_MAX / 1e6:g} MP (~1 minute at ~2 MP/s) a run may render: "
                                               "use fewer views (n) or a smaller image")
    _numbers(cfg, "camera.D", 4)
    _numbers(cfg, "camera.tilt_rpy_deg", 3, -180, 180)
    for key in ("fx", "fy"):
        _finite(cfg, f"camera.{key}", 0.0, strict=True)
    for key in ("cx", "cy", "skew", "xi", "max_elevation_deg", "min_depression_deg"):
        _finite(cfg, f"camera.{key}")
    from softgrasp.camera.model import build_camera

    cam = build_camera(cfg)
    with np.errstate(all="ignore"):
        pts = cam.scan_curve(np.linspace(0.0, 2 * np.pi, 360, endpoint=False))
    if not np.all(np.isfinite(pts)) or pts[:, 0].min() < 0 or pts[:, 1].min() < 0 \
            or pts[:, 0].max() > w - 1 or pts[:, 1].max() > h - 1:
        raise ConfigError("camera", f"the grasp plane's image curve leaves the {w}x{h} image with these "
                                    "intrinsics (fx, fy, cx, cy, skew, D, xi, tilt)")
    if any(float(v) != 0.0 for v in c.D):
        # the renderer and the scan lift pixels through the distortion's Newton inverse (20 steps at
        # most): a D that is no lens over the camera's field (not invertible there) leaves it not
        # converging on millions of rays (D = [0, 0, 0, -1] ran past 60 s) and the rays wrong.  The
        # field: from min_depression_deg below the horizon to max_elevation_deg above it (camera
        # frame: the optical axis points down), where it images inside the picture
        el = np.deg2rad(np.linspace(-float(c.min_depression_deg), float(c.max_elevation_deg), 27))
        az = np.linspace(0.0, 2 * np.pi, 48, endpoint=False)
        E, A = np.meshgrid(el, az)
        rays = np.stack([np.cos(E) * np.sin(A), -np.cos(E) * np.cos(A), -np.sin(E)], axis=-1).reshape(-1, 3)
        with np.errstate(all="ignore"):
            px = cam.project(rays)
            inside = np.all(np.isfinite(px), axis=1) & (px[:, 0] >= 0) & (px[:, 0] <= w - 1) \
                & (px[:, 1] >= 0) & (px[:, 1] <= h - 1)
            back = cam.lift(px[inside])
        cosang = np.sum(back * rays[inside], axis=1)
        err = float(np.degrees(np.arccos(np.clip(np.nanmin(cosang), -1, 1)))) if inside.any() and \
            np.all(np.isfinite(cosang)) else (0.0 if not inside.any() else float("inf"))
        if not err < ROUND_TRIP_DEG:
            raise ConfigError("camera.D", f"the distortion {list(map(float, c.D))} does not invert over the camera's "
                                          f"field (a ray projected and lifted back turns by {err:.3g}°, more than "
                                          f"{ROUND_TRIP_DEG:g}°): not a lens's (k1, k2, p1, p2)")


def validate(cfg) -> None:
    """Check what types cannot for the root's own keys; raise ConfigError naming the key.

    The stages check their own keys when they are built (their ``__post_init__``).
    """
    from omegaconf import OmegaConf as _OC

    # a deleted key first: the interpolations that name it (grasp.k1: ${k1}) would fail after it
    missing = _missing_keys(_schema_tree(), _OC.to_container(cfg))
    missing += [k for k in STAGE_KEYS if k not in cfg or cfg[k] is None]
    if missing:
        raise ConfigError(missing[0], "is missing (deleted by an override '~key'?); every key of the schema "
                                      "needs a value")
    _resolve_all(cfg)
    if int(cfg.n) < 3:
        raise ConfigError("n", f"need at least 3 views for a bounded visual hull, got n={cfg.n}")
    if int(cfg.n) > N_MAX:
        raise ConfigError("n", f"at most {N_MAX} views, got n={cfg.n}")
    if not 0 <= int(cfg.seed) <= SEED_MAX:
        raise ConfigError("seed", f"must lie in [0, {SEED_MAX}] (numpy seeds are integers >= 0), got {cfg.seed}")
    k1 = _finite(cfg, "k1", 0.0)
    k2 = _finite(cfg, "k2", 0.0)
    if k1 == 0 and k2 == 0:
        raise ConfigError("k1", "k1 and k2 are both 0: the criterion J would be constant")
    for key in ("pixel_sigma", "blur_sigma_px", "salt_pepper", "pose_xy_mm", "pose_z_mm",
                "pose_yaw_deg", "calib_center_px", "calib_xi"):
        _finite(cfg, f"noise.{key}", 0.0)
    if float(cfg.noise.salt_pepper) > 0.5:
        raise ConfigError("noise.salt_pepper", "is a fraction of pixels, at most 0.5")
    _check_noise(cfg)
    path = cfg.capture.path
    _finite(cfg, "capture.path.radius_mm", 0.0, strict=True)
    arc = _finite(cfg, "capture.path.arc_deg", 0.0, strict=True)
    if arc > 360:
        raise ConfigError("capture.path.arc_deg", f"at most 360, got {arc:g}")
    for key in ("start_deg", "fixed_yaw_deg"):
        _finite(cfg, f"capture.path.{key}")
    _finite(cfg, "capture.grasp_plane_z_mm")
    _check_heights(cfg)
    _check_policy(cfg)
    _check_band(cfg)
    h = cfg.object.get("height_mm")
    if h is not None:
        _in_range(cfg, "object.height_mm", 0.0, OBJECT_HEIGHT_MAX_MM, "the hand descends from over the top to the "
                  "grasp plane in a fixed 0.6 s; the simulated arm reaches 800 mm high", lo_open=True)
    if path.yaw_mode not in ("face_center", "fixed"):
        raise ConfigError("capture.path.yaw_mode", f"unknown {path.yaw_mode!r} (face_center, fixed)")
    if int(cfg.capture.retries) < 0:
        raise ConfigError("capture.retries", "must be >= 0")
    if int(cfg.capture.retries) > RETRIES_MAX:
        raise ConfigError("capture.retries", f"must lie in [0, {RETRIES_MAX}], got {cfg.capture.retries} (each retry of a "
                                             "view waits up to capture.timeout_ms)")
    if int(cfg.capture.timeout_ms) <= 0:
        raise ConfigError("capture.timeout_ms", f"must be > 0 (a frame's read timeout, ms), got {cfg.capture.timeout_ms}")
    if int(cfg.capture.timeout_ms) > TIMEOUT_MS_MAX:
        raise ConfigError("capture.timeout_ms", f"must lie in (0, {TIMEOUT_MS_MAX}] ms, got {cfg.capture.timeout_ms} "
                                                "(a device silent for a minute is not coming back; a stalled read would "
                                                "hold the run that long per retry)")
    # list-valued keys (a typed List accepts nested lists), whose absurd values used to surface
    # as TypeErrors or overflows
    _numbers(cfg, "object.color_bgr", 3, 0, 255, integer=True)
    _numbers(cfg, "capture.path.center_mm", 2)
    _check_camera(cfg)
