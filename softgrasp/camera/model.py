"""The unified (Mei) omnidirectional camera model, as in OpenCV's ``cv2.omnidir``.

Frames (docs/frames.md): the camera frame at yaw 0 has x_cam = +x_world,
y_cam = -y_world, z_cam = -z_world (the optical axis points down into the
mirror's field).  A camera-frame direction maps to the world by
``R = Rz(yaw) @ diag(1, -1, -1) @ R_tilt``.  Pixels are (u, v) = (column, row)
with OpenCV's convention that the centre of pixel (i, j) is at (j, i).

The model: a ray X is put on the unit sphere, Xs = X/|X|, shifted by ξ along z,
projected m = (xs, ys) / (zs + ξ), distorted by the radial-tangential model
D = (k1, k2, p1, p2) and mapped to pixels with K = [[fx, s, cx], [0, fy, cy]].
``project`` and ``lift`` are exact inverses (tested against cv2.omnidir).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["CameraModel", "rot_z", "camera_to_world", "FLIP"]

FLIP = np.diag([1.0, -1.0, -1.0])


def rot_z(yaw_rad: float) -> np.ndarray:
    """3x3 rotation by ``yaw_rad`` counter-clockwise about +z."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_xyz_deg(rpy_deg: tuple[float, float, float]) -> np.ndarray:
    r, p, y = np.deg2rad(rpy_deg)
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    return rot_z(y) @ ry @ rx


def camera_to_world(yaw_rad: float, tilt: np.ndarray | None = None) -> np.ndarray:
    """Rotation taking camera-frame directions to world directions at a hand yaw."""
    r = rot_z(yaw_rad) @ FLIP
    return r if tilt is None else r @ tilt


def _convert(key: str, need: str, value, fn):
    """``fn(value)``, or a ValueError naming ``key`` and what it needs."""
    try:
        return fn(value)
    except (TypeError, ValueError):
        raise ValueError(f"{key}: need {need}, got {value!r}") from None


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of a unified-model camera.

    Attributes:
        width, height: image size in pixels.
        fx, fy, cx, cy, skew: the camera matrix K, pixels.
        dist: (k1, k2, p1, p2), dimensionless.
        xi: the mirror parameter ξ (0 = pinhole, 1 = parabolic mirror).
        tilt_rpy_deg: the camera's mounting rotation relative to the nominal
            (optical axis straight down); (0, 0, 0) for a perfectly mounted camera.
        max_elevation_deg: rays steeper than this above the horizon miss the mirror
            (the image there is black).
        min_depression_deg: rays closer than this to straight down see the camera
            itself (the black blob at the image centre).
    """

    width: int = 640
    height: int = 480
    fx: float = 66.5
    fy: float = 66.5
    cx: float = 319.5
    cy: float = 239.5
    skew: float = 0.0
    dist: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    xi: float = 0.95
    tilt_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    max_elevation_deg: float = 45.0
    min_depression_deg: float = 80.0
    _cache: dict = field(default_factory=dict, compare=False, hash=False, repr=False)

    # ------------------------------------------------------------------ basics
    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def D(self) -> np.ndarray:
        return np.asarray(self.dist, dtype=float)

    @property
    def tilt(self) -> np.ndarray:
        return _rot_xyz_deg(self.tilt_rpy_deg)

    def key(self) -> tuple:
        """A hashable identity of the intrinsics (for caches)."""
        return (self.width, self.height, self.fx, self.fy, self.cx, self.cy, self.skew,
                tuple(self.dist), self.xi, tuple(self.tilt_rpy_deg),
                self.max_elevation_deg, self.min_depression_deg)

    def validate(self, where: str = "camera") -> None:
        """Raise ValueError naming the key when a parameter is not usable."""
        if self.width < 16 or self.height < 16:
            raise ValueError(f"{where}.image_size: {self.width}x{self.height} is too small")
        for k in ("fx", "fy"):
            v = getattr(self, k)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{where}.{k}: must be a positive focal length in pixels, got {v}")
        for k in ("cx", "cy", "skew", "xi"):
            if not np.isfinite(getattr(self, k)):
                raise ValueError(f"{where}.{k}: must be finite, got {getattr(self, k)}")
        if not (0.0 <= self.xi <= 1.5):
            raise ValueError(f"{where}.xi: {self.xi} is outside [0, 1.5]")
        if len(self.dist) != 4 or not np.all(np.isfinite(self.dist)):
            raise ValueError(f"{where}.D: need 4 finite numbers (k1, k2, p1, p2), got {self.dist}")

    # ------------------------------------------------------------- projection
    def project(self, rays_cam: np.ndarray) -> np.ndarray:
        """Project camera-frame directions or points (..., 3) to pixels (..., 2)."""
        x = np.asarray(rays_cam, dtype=float)
        xs = x / np.linalg.norm(x, axis=-1, keepdims=True)
        z = xs[..., 2] + self.xi
        mx, my = xs[..., 0] / z, xs[..., 1] / z
        mdx, mdy = self._distort(mx, my)
        u = self.fx * mdx + self.skew * mdy + self.cx
        v = self.fy * mdy + self.cy
        return np.stack([u, v], axis=-1)

    def lift(self, pixels: np.ndarray) -> np.ndarray:
        """Lift pixels (..., 2) to unit camera-frame rays (..., 3); exact inverse of project."""
        p = np.asarray(pixels, dtype=float)
        mdy = (p[..., 1] - self.cy) / self.fy
        mdx = (p[..., 0] - self.cx - self.skew * mdy) / self.fx
        mx, my = self._undistort(mdx, mdy)
        r2 = mx * mx + my * my
        # Mei's inverse: the point on the unit sphere whose shifted projection is m.
        fac = (self.xi + np.sqrt(np.maximum(1.0 + (1.0 - self.xi**2) * r2, 0.0))) / (r2 + 1.0)
        out = np.stack([fac * mx, fac * my, fac - self.xi], axis=-1)
        return out / np.linalg.norm(out, axis=-1, keepdims=True)

    def _distort(self, mx: np.ndarray, my: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k1, k2, p1, p2 = self.dist
        r2 = mx * mx + my * my
        rad = 1.0 + k1 * r2 + k2 * r2 * r2
        dx = mx * rad + 2.0 * p1 * mx * my + p2 * (r2 + 2.0 * mx * mx)
        dy = my * rad + p1 * (r2 + 2.0 * my * my) + 2.0 * p2 * mx * my
        return dx, dy

    def _undistort(self, mdx: np.ndarray, mdy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not any(self.dist):
            return mdx, mdy
        k1, k2, p1, p2 = self.dist
        mx, my = mdx.copy(), mdy.copy()
        # Newton's method on distort(m) = md; converges in a few steps for real lenses.
        for _ in range(20):
            r2 = mx * mx + my * my
            rad = 1.0 + k1 * r2 + k2 * r2 * r2
            drad = 2.0 * k1 + 4.0 * k2 * r2  # d rad / d r2 * 2
            fx = mx * rad + 2 * p1 * mx * my + p2 * (r2 + 2 * mx * mx) - mdx
            fy = my * rad + p1 * (r2 + 2 * my * my) + 2 * p2 * mx * my - mdy
            a = rad + mx * drad * mx + 2 * p1 * my + 6 * p2 * mx
            b = mx * drad * my + 2 * p1 * mx + 2 * p2 * my
            c = my * drad * mx + 2 * p1 * mx + 2 * p2 * my
            d = rad + my * drad * my + 6 * p1 * my + 2 * p2 * mx
            det = a * d - b * c
            det = np.where(np.abs(det) < 1e-12, 1e-12, det)
            sx = (d * fx - b * fy) / det
            sy = (a * fy - c * fx) / det
            mx, my = mx - sx, my - sy
            if max(np.max(np.abs(sx), initial=0), np.max(np.abs(sy), initial=0)) < 1e-13:
                break
        return mx, my

    # ------------------------------------------------------------ grasp plane
    def plane_dirs_cam(self, theta_rad: np.ndarray) -> np.ndarray:
        """Camera-frame unit directions of the horizontal grasp plane.

        ``theta_rad`` is the scan angle: clockwise from the hand's forward
        direction (image-up for a perfectly mounted camera), i.e. a compass
        bearing when the hand's yaw is 0.
        """
        th = np.asarray(theta_rad, dtype=float)
        hand = np.stack([np.sin(th), np.cos(th), np.zeros_like(th)], axis=-1)
        return hand @ (FLIP @ self.tilt)  # row-vector form of tilt.T @ FLIP @ hand

    def scan_curve(self, theta_rad: np.ndarray) -> np.ndarray:
        """Pixels (..., 2) where the grasp plane's direction θ images.

        For a perfectly mounted camera with fx = fy and no distortion this is the
        paper's circle p(θ) = (cx + r sinθ, cy - r cosθ) with r = fx/ξ; in general it
        is whatever the calibrated model says.
        """
        return self.project(self.plane_dirs_cam(theta_rad))

    def scan_radius_px(self) -> float:
        """Mean radius (px) of the scan curve about (cx, cy): the paper's r."""
        th = np.linspace(0.0, 2.0 * np.pi, 360, endpoint=False)
        p = self.scan_curve(th)
        return float(np.mean(np.hypot(p[:, 0] - self.cx, p[:, 1] - self.cy)))

    def pixel_rays(self, supersample: int = 1) -> np.ndarray:
        """Camera-frame unit rays through every pixel centre, (H, W, 3); cached."""
        key = ("rays", supersample)
        if key not in self._cache:
            jj, ii = np.meshgrid(np.arange(self.width, dtype=float), np.arange(self.height, dtype=float))
            self._cache[key] = self.lift(np.stack([jj, ii], axis=-1)).astype(np.float64)
        return self._cache[key]

    # --------------------------------------------------------------- factories
    @classmethod
    def from_dict(cls, d: dict, where: str = "camera") -> "CameraModel":
        """Build from the ``camera:`` block of a dataset.yaml or camera file."""
        try:
            model = d.get("model", "mei")
            if model != "mei":
                raise ValueError(f"{where}.model: only 'mei' is supported, got {model!r}")
            size = d["image_size"]
            if not isinstance(size, (list, tuple)) or len(size) != 2:
                raise ValueError(f"{where}.image_size: need [width, height] in pixels, got {size!r}")
            w, h = _convert(f"{where}.image_size", "two whole numbers of pixels", size, lambda v: [int(x) for x in v])
            K = _convert(f"{where}.K", "a 3x3 matrix of numbers", d["K"], lambda v: np.asarray(v, dtype=float))
            if K.shape != (3, 3):
                raise ValueError(f"{where}.K: need a 3x3 matrix, got shape {K.shape}")
            xi = _convert(f"{where}.xi", "a number", d["xi"], float)
            dist = _convert(f"{where}.D", "4 numbers (k1, k2, p1, p2)", d.get("D", (0, 0, 0, 0)),
                            lambda v: tuple(float(x) for x in v))
            cam = cls(width=w, height=h, fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2],
                      skew=K[0, 1], dist=dist, xi=xi,
                      tilt_rpy_deg=tuple(float(x) for x in d.get("tilt_rpy_deg", (0, 0, 0))),
                      max_elevation_deg=float(d.get("max_elevation_deg", 45.0)),
                      min_depression_deg=float(d.get("min_depression_deg", 80.0)))
        except KeyError as e:
            raise ValueError(f"{where}: missing key {e.args[0]!r}") from None
        except (TypeError, ValueError) as e:
            if str(e).startswith(where):
                raise
            raise ValueError(f"{where}: {e}") from None
        cam.validate(where)
        return cam

    def to_dict(self) -> dict:
        """The ``camera:`` block of a dataset.yaml (plain lists and floats)."""
        return {
            "model": "mei",
            "image_size": [int(self.width), int(self.height)],
            "K": self.K.tolist(),
            "D": [float(x) for x in self.dist],
            "xi": float(self.xi),
            "tilt_rpy_deg": [float(x) for x in self.tilt_rpy_deg],
            "max_elevation_deg": float(self.max_elevation_deg),
            "min_depression_deg": float(self.min_depression_deg),
        }

    def with_changes(self, **kw) -> "CameraModel":
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "_cache"}
        d.update(kw)
        return CameraModel(**d)


def build_camera(cfg) -> CameraModel:
    """The run's camera model from the config: ``camera.file`` (a calibration YAML) or the numbers
    under ``camera`` (fx, fy, cx, cy, skew, D, xi, ...), through :meth:`CameraModel.from_dict`.

    Raises:
        ConfigError: a camera number is unusable (the key, e.g. ``camera.xi``).
        InputError: the camera file is (file and line).
    """
    from omegaconf import DictConfig, OmegaConf

    from softgrasp.errors import ConfigError

    c = cfg.camera
    if c.get("file"):
        from softgrasp.camera.files import read_camera_file

        return read_camera_file(c.file)
    d = OmegaConf.to_container(c, resolve=True) if isinstance(c, DictConfig) else dict(c)
    block = {"model": "mei", "image_size": d.get("image_size"), "D": d.get("D"), "xi": d.get("xi"),
             "K": [[d.get("fx"), d.get("skew"), d.get("cx")], [0.0, d.get("fy"), d.get("cy")], [0.0, 0.0, 1.0]],
             "tilt_rpy_deg": d.get("tilt_rpy_deg"), "max_elevation_deg": d.get("max_elevation_deg"),
             "min_depression_deg": d.get("min_depression_deg")}
    try:
        return CameraModel.from_dict(block, where="camera")
    except ValueError as e:
        msg = str(e)
        key, _, rest = msg.partition(": ")
        if key == "camera.K":  # the numbers of K are the config's fx, fy, cx, cy, skew
            key = "camera"
        raise ConfigError(key if key.startswith("camera") else "camera", rest or msg) from None
