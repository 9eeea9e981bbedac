"""``segment=background``: the view against the empty scene at the same pose (``view.background``).

The background pass (a dataset's ``background`` column, or ``capture.backgrounds=true`` in the
simulator) is the scene without the object, from the same pose.  Per view:

1. **Exposure match.**  Pixels far from the object (farther than ``far_px`` from any pixel that
   differs from the background by more than ``rough_levels`` after removing the median offset)
   fit, per channel, a gain and an offset ``I ≈ g·B + o`` by least squares with two rounds of
   trimming at 3 robust σ (MAD), so a few levels of exposure or white-balance drift between the
   two passes cancel: ``B' = g·B + o``.  A channel whose background hardly varies (std under 4
   levels) gets the offset only.
2. **Noise.**  σ = 1.4826·MAD of the residual ``I - B'`` on those of them that are lit (all
   channels pooled), floored at ``sigma_floor`` (a noiseless render still has its 8-bit
   rounding).  The black outside an omnidirectional camera's mirror is left out: its noise is
   clipped at 0 (a JPEG leaves it flat), and pooled it halved σ (1.48 for 2.96 on capture=mujoco's
   views at noise=paper).
3. **Score** = |I - B'| (Euclidean, BGR, 8-bit levels).  A mixed pixel is (1-c)·B + c·O, so
   |I - B| = c·|O - B|: linear in the pixel's object coverage, which the sub-pixel scan needs.
4. **Shadows** (``shadow: true``).  A shadow the object casts scales the background's light:
   I ≈ α·B' with α < 1, a darkening along B''s own colour direction with almost no change of
   chromaticity.  Each candidate pixel's difference is split into the part along B'
   (α = I·B'/|B'|², the brightness ratio) and the rest, the chromatic residual
   ``|I - α·B'|``.  A pixel with ``shadow_min_ratio <= α < 1`` whose chromatic residual is at
   most ``shadow_chroma``·min(1-α, α)·|B'| + k·σ (a fraction of the darkening and of the shadowed
   brightness: a dark object face of the wall's own hue is not a shadow) is shadow-like: its score is the chromatic residual
   alone (over a shadowed background (1-c)·αB + c·O that residual is c·|O⊥|, still linear in
   coverage) and it is object only if that residual exceeds that bound.
   The price: an object of the background's own hue that is darker than it by less than
   ``1 - shadow_min_ratio`` (a dark-grey object before a light-grey wall) looks like a shadow;
   switch the test off with ``shadow=false`` for such scenes.  **Off by default**: by colour alone a
   cast shadow and a dark face of the wall's own hue are the same (a wooden prism before a beige
   wall, measured on capture=mujoco: the test cut its shaded face and the views' cones had no
   common area), and the two mistakes are not equal: a shadow kept as object widens a silhouette
   (the visual hull stays an outer bound, and a shadow in some views only is caught by
   ``checks``' gap test), a face taken for shadow cuts the object.  Turn it on where the object's
   shadow falls on the scan band (a low light) and the object's colour differs from the wall's.
5. **Highlights.**  A specular highlight is a brightening (α > 1, usually towards white): it is
   never taken for a shadow, so it stays object; where a highlight happens to match the
   background, the hole it leaves inside the object's blob is filled (holes up to
   ``fill_holes_px`` pixels, enclosed by the mask; 0 = off).
6. **Mask**: the signed difference I - B' averaged over a (2·``smooth_px``+1)² box above
   ``k_sigma`` times that average's own σ (measured on the same far pixels), and each pixel's
   score above ``k_sigma_pixel``·σ; then opening, closing and small-blob removal exactly as
   ``segment=redness`` does (its helpers; a thin silhouette the opening removed on the scan band is
   kept).  The average keeps a face a few σ from the wall (a white
   prism's shaded face) and averages out what oscillates about the background (JPEG ringing beside
   a strong edge, which the per-pixel test at 6σ let through as object and the views disagreed);
   the per-pixel test keeps the mask from growing by the box beside a strong edge.
   ``smooth_px=0``: score above ``k_sigma``·σ alone, as before.
7. **Is it this pose's background?**  An object covers part of the image; a background from
   another pose (or another scene) differs from the view almost everywhere.  Over the lit part of
   the image (the background's pixels with a channel of at least 20 levels: the black outside an
   omnidirectional camera's mirror says nothing) the share of pixels whose score exceeds k·σ is
   measured on the exposure match's grid, against k·σ with σ pooled over all the far pixels, black
   ones included (a wrong background inflates the lit pixels' σ by its own mismatch, which would
   hide it; the black pixels keep that σ at the noise); above ``max_changed_fraction`` the view is refused, in
   one line giving that share, the median difference there and σ.  Measured in the simulator
   (noise=paper): 3-4 % for the rectangular prism 10 mm off the ring's centre, 32 % for it as
   close to a camera as the rig allows (23 mm), 93-99 % against the background of the next or
   the previous pose at n=12 (30° away); a pose only 10° away (n=36) differs over 32-64 %, and 20
   of 36 such views pass the default 0.5 (that run ends ok, its IoU against the exact-cone hull
   0.975 instead of 0.995, the 16 others listed as skipped for this reason).

A view without a background is refused (StageError naming the view): record a background
pass, or use ``segment=color``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from softgrasp.errors import ConfigError, StageError
from softgrasp.stages.base import View, ViewStage, register
from softgrasp.stages.segment.base import Segmentation
from softgrasp.stages.segment.redness import _disk, clean_mask, scan_band

__all__ = ["BackgroundSegment", "match_background", "matched_background", "background_score", "changed_fraction"]

_MAD = 1.4826  # MAD -> σ of a normal distribution
_DARK = 20  # levels: a background pixel with every channel below this is black (no evidence of a match)
#: what the scan found when no object crosses its circle, and what to try (the one-line error)
NO_CHANGE = "nothing differs from the background"
NO_CHANGE_HINT = "is the object in front of the cameras, and was the background pass taken without it?"


def _grid(shape: tuple[int, ...], stride: int) -> int:
    """The step of the sampling grid: ``stride``, or every pixel of a small image."""
    return max(1, min(int(stride), min(shape[:2]) // 120))


def match_background(image: np.ndarray, background: np.ndarray, rough_levels: float = 25.0, far_px: int = 12,
                     stride: int = 5) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, float]:
    """The per-channel gain and offset taking ``background`` to ``image`` away from the object.

    Returns (gain (3,), offset (3,), σ of the residual on the lit far pixels (levels, unfloored),
    those pixels' mask on the ``stride`` grid (bool), σ pooled over every far pixel, black ones
    included (what the pose check is calibrated on: a background from another pose inflates the
    lit pixels' σ, not the black's)).  Least squares on every ``stride``-th pixel of each row and
    column that is farther than ``far_px`` from a rough object mask, trimmed twice at 3 robust σ.
    """
    stride = _grid(image.shape, stride)
    img = image[::stride, ::stride].astype(np.float32)
    bg = background[::stride, ::stride].astype(np.float32)
    d = img - bg
    med = np.median(d.reshape(-1, 3), axis=0)
    rough = (np.abs(d - med).max(axis=2) > rough_levels).astype(np.uint8)
    r_far = int(np.ceil(far_px / stride))
    far = (cv2.dilate(rough, _disk(r_far)) if r_far > 0 else rough) == 0
    if far.sum() < 50:  # the object (or a change) near everything: the pixels outside the rough mask
        far = rough == 0
    if far.sum() < 50:  # a change everywhere: nothing to match against
        r = d - med
        sig = _MAD * float(np.median(np.abs(r - np.median(r, axis=0))))
        return np.ones(3), med.astype(float), sig, far, sig
    I = img[far].astype(float)  # (M, 3)
    B = bg[far].astype(float)
    gain, off = np.ones(3), med.astype(float).copy()
    keep = np.ones(len(I), bool)
    sigma = 0.0
    for _ in range(3):
        for ch in range(3):
            x, y = B[keep, ch], I[keep, ch]
            if len(x) >= 10 and x.std() >= 4.0:
                xm, ym = x.mean(), y.mean()
                g = float(((x - xm) * (y - ym)).sum() / ((x - xm) ** 2).sum())
                gain[ch], off[ch] = g, ym - g * xm
            else:
                gain[ch], off[ch] = 1.0, float(np.median(y - x)) if len(x) else 0.0
        r = I - (B * gain + off)
        sigma = _MAD * float(np.median(np.abs(r - np.median(r, axis=0))))
        keep = np.all(np.abs(r) <= max(3.0 * sigma, 1.0), axis=1)
    # σ of the sensor: on the lit far pixels only.  The black outside an omnidirectional camera's
    # mirror has its noise clipped at 0 (and a JPEG leaves it flat): pooled, it halved σ on
    # capture=mujoco's views (1.48 for 2.96) and put k·σ under JPEG's ringing
    lit = B.max(axis=1) >= _DARK
    if lit.sum() >= 50:
        r = I[lit] - (B[lit] * gain + off)
        far = far.copy()
        far[far] = lit
        return gain, off, _MAD * float(np.median(np.abs(r - np.median(r, axis=0)))), far, sigma
    return gain, off, sigma, far, sigma


def matched_background(background: np.ndarray, gain: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """B' = gain·B + offset per channel (float32, (H, W, 3))."""
    m = np.zeros((3, 4), np.float32)
    m[np.arange(3), np.arange(3)] = gain
    m[:, 3] = offset
    return cv2.transform(background.astype(np.float32), m)


def background_score(image: np.ndarray, matched: np.ndarray) -> np.ndarray:
    """|I - B'| per pixel (float32, 8-bit levels): linear in the object's coverage."""
    d = cv2.subtract(image.astype(np.float32), matched)
    sq = cv2.transform(cv2.multiply(d, d), np.ones((1, 3), np.float32))
    return cv2.sqrt(sq).reshape(image.shape[:2])


def changed_fraction(background: np.ndarray, score: np.ndarray, changed: np.ndarray,
                     stride: int = 5) -> tuple[float, np.ndarray, int]:
    """How much of the image differs from the background: the share of the background's lit pixels
    (a channel at least 20 levels) that ``changed`` (bool, (H, W): the detection) marks, the scores
    of those pixels and the number of lit pixels looked at, on every ``stride``-th pixel of each row
    and column (the exposure match's grid)."""
    st = _grid(background.shape, stride)
    b = background[::st, ::st]
    lit = np.maximum(np.maximum(b[..., 0], b[..., 1]), b[..., 2]) >= _DARK  # (a strided .max(axis=2): 20x slower)
    s = score[::st, ::st][lit]
    over = s[changed[::st, ::st][lit]]
    return (over.size / s.size if s.size else 0.0), over, int(s.size)


@register("segment", "background")
@dataclass
class BackgroundSegment(ViewStage):
    """Background difference: |I - B'| against the exposure-matched empty scene (8-bit levels),
    object above ``k_sigma``·σ (σ the sensor noise measured per view), shadow-like darkenings
    left out (``shadow``), then the redness stage's noise elimination.  See the module's doc."""

    name = "segment"
    per_pixel_background = True  # Segmentation.background is each pixel's: the scan reads WIDE_ROWS rows across an edge (band.band_crop's reach)
    k_sigma: float = 6.0  # object: score above k·σ
    sigma_floor: float = 1.0  # σ is at least this (levels): a noiseless render still rounds to 8 bits
    rough_levels: float = 25.0  # a first object mask (after the median offset) for choosing the far pixels
    far_px: int = 12  # the exposure match uses pixels farther than this from that mask
    shadow: bool = False  # leave out darkenings along the background's colour (cast shadows); off: see the doc
    shadow_min_ratio: float = 0.35  # a shadow keeps at least this fraction of the background's brightness
    shadow_chroma: float = 0.2  # chromatic residual a shadow may have, relative to min(darkening, brightness)
    open_px: int = 1
    close_px: int = 1
    min_area_px: int = 30
    fill_holes_px: int = 400  # holes enclosed by the object's mask up to this area are filled (highlights)
    max_changed_fraction: float = 0.5  # a background differing from the view over more of its lit part is refused
    smooth_px: int = 1  # the mask is found on I - B' averaged over a (2r+1)² box (0: per pixel); see _detect
    k_sigma_pixel: float = 3.0  # ... and each of its pixels differs by more than this many σ (smooth_px > 0)

    def __post_init__(self) -> None:
        for key in ("open_px", "close_px", "min_area_px", "far_px", "fill_holes_px", "smooth_px"):
            if int(getattr(self, key)) < 0:
                raise ConfigError(key, f"must be >= 0, got {getattr(self, key)}")
        if int(self.smooth_px) > 10:
            raise ConfigError("smooth_px", f"must lie in [0, 10] px (a box wider than 21 px merges the object with "
                                           f"what is beside it), got {self.smooth_px}")
        for key in ("k_sigma", "k_sigma_pixel", "sigma_floor", "rough_levels"):
            v = float(getattr(self, key))
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(key, f"must be finite and > 0, got {getattr(self, key)}")
        if not 0.0 <= float(self.shadow_min_ratio) < 1.0:
            raise ConfigError("shadow_min_ratio", f"must lie in [0, 1), got {self.shadow_min_ratio}")
        if not (np.isfinite(float(self.shadow_chroma)) and float(self.shadow_chroma) >= 0):
            raise ConfigError("shadow_chroma", f"must be finite and >= 0, got {self.shadow_chroma}")
        if not 0.0 < float(self.max_changed_fraction) <= 1.0:
            raise ConfigError("max_changed_fraction", f"is a fraction of the image, in (0, 1] (1: no check), "
                                                      f"got {self.max_changed_fraction}")

    def __call__(self, view: View) -> Segmentation:
        img, bg = view.image, view.background
        if bg is None:
            raise StageError("segment", "the view has no background (the empty scene at its pose): "
                                        "record a background pass (the dataset's background column; "
                                        "capture.backgrounds=true in the simulator; capture.extra.background "
                                        "for capture=opencv) or use segment=color",
                             view.index)
        if img.ndim != 3 or img.shape[2] != 3 or img.size == 0:
            raise ValueError(f"segment: need an (H, W, 3) colour image, got shape {img.shape}")
        if bg.shape != img.shape:
            raise StageError("segment", f"the background is {bg.shape[1]}x{bg.shape[0]}, the view "
                                        f"{img.shape[1]}x{img.shape[0]}", view.index)
        return self.segment(img, bg, view.index, scan_band(view.camera, img.shape))

    def _detect(self, img: np.ndarray, matched: np.ndarray, far: np.ndarray, score: np.ndarray,
                sigma: float) -> np.ndarray:
        """The object's pixels: the difference I - B' averaged per channel over a (2·smooth_px + 1)²
        box above ``k_sigma``·σ of that average (measured on the far pixels, so a sensor's
        correlated noise is measured as it is), and the pixel's own |I - B'| above
        ``k_sigma_pixel``·σ (``sigma``: the residual's, per pixel).

        Averaging the signed difference keeps a face that differs from the wall by a few σ of one
        pixel (a white prism's shaded face before an off-white wall: ~10 levels, σ ≈ 3) and shrinks
        what oscillates about the background (a JPEG block's ringing beside a strong edge); the
        pixel's own test keeps the mask from growing by the box's half-width beside a strong edge.
        smooth_px = 0: |I - B'| > k_sigma·σ alone."""
        r = int(self.smooth_px)
        if r == 0:
            return score > float(self.k_sigma) * sigma
        d = cv2.blur(cv2.subtract(img.astype(np.float32), matched), (2 * r + 1, 2 * r + 1))
        st = _grid(img.shape, 5)  # match_background's grid, on which ``far`` is given
        res = d[::st, ::st][far] if far.any() else d.reshape(-1, 3)
        sigma_avg = _MAD * float(np.median(np.abs(res - np.median(res, axis=0))))
        sig_avg = max(sigma_avg, float(self.sigma_floor) / (2 * r + 1))  # 8-bit rounding, averaged
        return (background_score(d, np.zeros_like(d)) > float(self.k_sigma) * sig_avg) & (
            score > float(self.k_sigma_pixel) * sigma)

    def segment(self, img: np.ndarray, bg: np.ndarray, view: int | None = None,
                band: np.ndarray | None = None) -> Segmentation:
        """The segmentation of ``img`` against ``bg``; StageError (naming ``view``) when ``bg`` is not
        the empty scene at the view's pose (it differs over more than ``max_changed_fraction``).
        ``band``: the pixels the scan reads (clean_mask keeps a thin silhouette there)."""
        gain, off, sigma, far, sigma_pooled = match_background(img, bg, float(self.rough_levels), int(self.far_px))
        sigma = max(sigma, float(self.sigma_floor))
        matched = matched_background(bg, gain, off)
        score = background_score(img, matched)
        thr = float(self.k_sigma) * sigma
        # is it this pose's background? on the pooled σ: a wrong background inflates the lit pixels'
        # σ (its own mismatch is the residual) and would hide itself
        thr_pose = float(self.k_sigma) * max(sigma_pooled, float(self.sigma_floor))
        changed, over, n_lit = changed_fraction(bg, score, score > thr_pose)
        if n_lit >= 100 and changed > float(self.max_changed_fraction):
            raise StageError("segment", f"the background differs from the view over {100 * changed:.0f} % of the lit "
                                        f"image (by {np.median(over):.0f} levels in the median there; the sensor "
                                        f"noise σ is {max(sigma_pooled, float(self.sigma_floor)):.1f} levels): is it "
                                        f"from another pose? re-record the "
                                        f"background pass at this pose (segment.max_changed_fraction="
                                        f"{float(self.max_changed_fraction):g})", view)
        mask = self._detect(img, matched, far, score, sigma)
        if self.shadow:
            idx = np.flatnonzero(mask)
            if len(idx):
                I = img.reshape(-1, 3)[idx].astype(np.float32)
                Bp = matched.reshape(-1, 3)[idx]
                bb = np.maximum(np.einsum("ij,ij->i", Bp, Bp), 1e-6)
                alpha = np.einsum("ij,ij->i", I, Bp) / bb
                chroma = np.linalg.norm(I - alpha[:, None] * Bp, axis=1)
                # the chromatic change a shadow may carry: a fraction of the darkening (1-α)|B'|, and of
                # the shadowed brightness α|B'| (else a dark object face of the wall's hue passes as shadow)
                allow = thr + float(self.shadow_chroma) * np.minimum(1.0 - alpha, alpha) * np.sqrt(bb)
                like = (alpha >= float(self.shadow_min_ratio)) & (alpha < 1.0) & (chroma <= allow)
                s_idx = idx[like]
                score.reshape(-1)[s_idx] = chroma[like]
                mask.reshape(-1)[s_idx] = False  # chroma <= allow: not object
        mask = mask.view(np.uint8)
        clean_mask(mask, int(self.open_px), int(self.close_px), int(self.min_area_px), int(self.fill_holes_px),
                   band=band)
        return Segmentation(mask=mask, score=score, no_object=NO_CHANGE, no_object_hint=NO_CHANGE_HINT,
                            background=matched)
