"""Stages a lab writes outside softgrasp, as docs/extending.md describes: plain classes named by
``_target_`` on the command line or in the lab's own config.  Nothing here subclasses softgrasp's
bases except where that is the simplest way; the contract is the call and the returned type.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from softgrasp.errors import StageError
from softgrasp.stages.scan import ScanResult
from softgrasp.stages.scan.circle import find_arcs, scan_curve_samples
from softgrasp.stages.segment import Segmentation


class GreenSegment:
    """A lab's segmentation: 'object' where R - (G+B)/2 clears a threshold (its own numpy code),
    cleaned by one opening and one closing with a 3x3 square.  Counts the views it is shown."""

    per_view = True
    calls: list[int] = []

    def __init__(self, threshold: float = 40.0):
        self.threshold = float(threshold)

    def __call__(self, view) -> Segmentation:
        GreenSegment.calls.append(view.index)
        img = view.image.astype(np.float32)
        score = img[..., 2] - 0.5 * (img[..., 0] + img[..., 1])
        mask = (score > self.threshold).astype(np.uint8)
        k = np.ones((3, 3), np.uint8)
        mask = cv2.morphologyEx(cv2.morphologyEx(mask, cv2.MORPH_OPEN, k), cv2.MORPH_CLOSE, k)
        return Segmentation(mask=mask, score=score)


class HalfMaxScan:
    """A lab's scan: the object's arc on the scan curve from the mask, each end placed where the
    score, read along the curve, crosses halfway from the background's median score to the arc's
    (linear interpolation between samples)."""

    per_view = True
    name = "half_max_scan"

    def __init__(self, samples: int = 4096):
        self.samples = int(samples)

    def __call__(self, view) -> ScanResult:
        th, pts, _ = scan_curve_samples(view.camera, self.samples)
        seg = view.segmentation
        s = cv2.remap(seg.score, pts[:, 0].astype(np.float32)[None], pts[:, 1].astype(np.float32)[None],
                      cv2.INTER_LINEAR)[0]
        inside = seg.mask[np.round(pts[:, 1]).astype(int), np.round(pts[:, 0]).astype(int)] > 0
        arcs = find_arcs(inside)
        if not arcs:
            raise StageError(self.name, "no object arc", view.index)
        f, l = max(arcs, key=lambda a: (a[1] - a[0]) % len(th))
        n = len(th)
        def cross(i_out: int, i_in: int) -> float:
            """Where s crosses halfway between the background and the object read 15-30 samples
            (~2-3 px) to either side, interpolated between the two samples at the mask's edge."""
            d = 1 if i_in > i_out else -1
            obj = float(np.median(s[(i_in + d * np.arange(15, 30)) % n]))
            bg = float(np.median(s[(i_out - d * np.arange(15, 30)) % n]))
            level = 0.5 * (obj + bg)
            start = i_out - 20 * d  # 41 samples in walk order, from outside in, centred on the edge
            v = s[(start + d * np.arange(41)) % n] - level
            j = np.flatnonzero(np.sign(v[:-1]) != np.sign(v[1:]))
            j = int(j[np.argmin(np.abs(j - 20))]) if len(j) else 20  # the crossing nearest the mask's edge
            return start + d * (j + v[j] / (v[j] - v[j + 1]))

        pos_s, pos_e = cross(f - 1, f), cross(l + 1, l)
        t_s, t_e = (pos_s * 2 * np.pi / n) % (2 * np.pi), (pos_e * 2 * np.pi / n) % (2 * np.pi)
        p = view.camera.scan_curve(np.array([t_s, t_e]))
        return ScanResult(theta_s=float(t_s), theta_e=float(t_e), p_s=p[0], p_e=p[1],
                          arcs_deg=[(float(np.rad2deg(th[f])), float(np.rad2deg(th[l])))], chosen=0,
                          method="half_max", profile_theta=th, profile_score=s)


class HullLogger:
    """A run stage a lab inserts between the hull and the edge filter: appends each hull's area
    (mm²) to a file and passes the hull on untouched (returns None)."""

    def __init__(self, path: str = "hull_areas.txt"):
        self.path = Path(path)

    def __call__(self, hull, ctx):
        with self.path.open("a") as f:
            f.write(f"{hull.polygon.area:.9f}\n")
        return None


class DropView:
    """A view stage that refuses one view (a lab's glare detector, say)."""

    per_view = True
    name = "glare_check"

    def __init__(self, view: int = 3):
        self.view = int(view)

    def __call__(self, view):
        if view.index == self.view:
            raise StageError(self.name, "glare on the object", view.index)
        return None


class NotAStage:
    """Has no __call__: refused as a stage."""

    def __init__(self, **kw):
        self.kw = kw


class KeepFirst:
    """A view stage that refuses every view from ``n`` on (a lab's filter gone wrong, say)."""

    per_view = True
    name = "keep_first"

    def __init__(self, n: int = 4):
        self.n = int(n)

    def __call__(self, view):
        if view.index >= self.n:
            raise StageError(self.name, "refused by the filter", view.index)
        return None
