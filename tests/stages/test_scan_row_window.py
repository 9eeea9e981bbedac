"""Without a per-pixel background, each row's crossing is summed again near its first estimate
(scan.row_window_px, 1.0 by default; softgrasp/stages/scan/circle.py ``_window_share``); with one,
on the rows whose two colours are close in hue (scan.background_row_window_px, on the rows whose
hue contrast is below scan.background_row_window_contrast: tests/stages/test_scan_hue_gate.py).

A row's coverage is clipped to [0, 1], so on noisy colours a pixel of the background reads a little
object (≥ 0) and one of the object a little background (≤ 1): summed over the whole row, those
biases add up to a wider arc.  The edge crosses one or two pixels of a row, so summing only the
pixels within 1 px of the first estimate (the rest counted wholly background or object) keeps the
sum and drops most of the bias.  The references are the rows' and sectors' drawn edges.
"""

from __future__ import annotations

import numpy as np
import pytest

from softgrasp.errors import ConfigError
from softgrasp.stages.scan import CoverageScan
from softgrasp.stages.scan.circle import _window_share, scan_view
from softgrasp.stages.segment import RednessSegment
from softgrasp.stages.segment.redness import segment

from .test_scan_circle import CAM, sector_image

K = 13  # pixels a row reads (2·win + 1 for the default levels)


def _rows(edges: np.ndarray, sigma: float, rng) -> np.ndarray:
    """Clipped noisy coverage of rows whose straight edge lies at ``edges`` (in the share's units:
    pixel k spans [k - 0.5, k + 0.5], background below the edge)."""
    k = np.arange(K)
    cover = np.clip(k[None, :] + 0.5 - edges[:, None], 0.0, 1.0)  # the object's share of pixel k
    return np.clip(cover + rng.normal(0.0, sigma, cover.shape), 0.0, 1.0)


def test_the_window_keeps_an_exact_rows_crossing():
    edges = np.linspace(4.6, 8.4, 39)
    c = _rows(edges, 0.0, np.random.default_rng(0))
    keep = np.ones_like(c, bool)
    whole = -0.5 + (1.0 - c).sum(axis=1)
    assert whole == pytest.approx(edges, abs=1e-12)
    for obj_right in (True, False):  # the same row read from either side
        cc = c if obj_right else c[:, ::-1]
        got = _window_share(cc, keep, np.full(len(c), obj_right), whole, 1.0)
        assert got == pytest.approx(edges, abs=1e-12)


def test_the_window_removes_the_clipped_noises_bias():
    rng = np.random.default_rng(1)
    edges = rng.uniform(5.5, 7.5, 4000)
    c = _rows(edges, 0.15, rng)
    keep = np.ones_like(c, bool)
    whole = -0.5 + (1.0 - c).sum(axis=1)
    win = _window_share(c, keep, np.ones(len(c), bool), whole, 1.0)
    # whole row: each wholly covered pixel's clipped noise is biased by σ/√(2π) = 0.060 (towards the
    # object on the background side, the background on the object side); 6-7 background pixels
    # against 5-6 object ones leave ~0.06 px of net bias, and the noise of all 13 pixels
    e_whole, e_win = whole - edges, win - edges
    assert abs(e_whole.mean()) > 0.04
    assert abs(e_win.mean()) < 0.015
    # noise: a wholly covered pixel's clipped noise has variance σ²(1/2 - 1/2π) = 0.34σ², a straddling
    # one's up to σ²; the window reads the straddling pixel and one whole one, the whole row the
    # straddling one and 12 whole ones: an rms ratio of about sqrt(1.34 / 5.08) = 0.51 (0.55 here: near
    # a pixel's border the window holds a third pixel)
    assert np.sqrt((e_win ** 2).mean()) < 0.6 * np.sqrt((e_whole ** 2).mean())


def _noisy_red_scan(seed: int, row_window_px):
    """The red sector (30°-47.3°) with σ = 6 levels of pixel noise, scanned by redness's coverage."""
    a, b = 30.0, 47.3
    rng = np.random.default_rng(seed)
    clean = sector_image([(a, b)]).astype(float)
    img = np.clip(np.rint(clean + rng.normal(0, 6, clean.shape)), 0, 255).astype(np.uint8)
    seg = segment(img, RednessSegment())
    scan = CoverageScan() if row_window_px == "default" else CoverageScan(row_window_px=row_window_px)
    s = scan_view(seg.mask, seg.score, CAM, scan, view=7, image_bgr=img)
    return np.rad2deg(s.theta_s) - a, np.rad2deg(s.theta_e) - b, s.method


@pytest.mark.slow
def test_a_noisy_red_sectors_edges_are_closer_with_the_window():
    old = [_noisy_red_scan(k, None) for k in range(10)]
    new = [_noisy_red_scan(k, 1.0) for k in range(10)]
    assert all(m == "coverage" for *_, m in old + new)
    e_old, e_new = (np.array([e[:2] for e in r]).ravel() for r in (old, new))
    rms_old, rms_new = np.sqrt((e_old ** 2).mean()), np.sqrt((e_new ** 2).mean())
    assert rms_new < 0.8 * rms_old
    assert rms_new < 0.025  # measured 0.017 (0.030 over the whole rows)


def test_the_row_window_is_checked():
    for key in ("row_window_px", "background_row_window_px"):
        with pytest.raises(ConfigError, match=key):
            CoverageScan(**{key: 0.1})
        with pytest.raises(ConfigError, match=key):
            CoverageScan(**{key: True})
        assert getattr(CoverageScan(**{key: None}), key) is None


def test_the_window_is_the_default_for_rows_read_against_their_median_colours():
    """The default scan (the class's and conf/scan/coverage.yaml's) sums redness's rows near their crossing,
    and the rows with their own background near theirs where the two colours are within 30 levels of hue
    contrast (whole otherwise), and equals the window set by hand."""
    from softgrasp.compose import compose_config

    default = (CoverageScan().row_window_px, CoverageScan().background_row_window_px,
               CoverageScan().background_row_window_contrast)
    assert default == (1.0, 1.0, 30.0)
    for name in ("coverage", "crossing", "binary"):
        scan = compose_config([f"scan={name}"]).scan
        assert (scan.row_window_px, scan.background_row_window_px, scan.background_row_window_contrast) == default
    assert _noisy_red_scan(3, 1.0) == _noisy_red_scan(3, "default") != _noisy_red_scan(3, None)


def test_each_window_reads_only_its_own_rows():
    """row_window_px reaches only the rows read against the colours beside the edge, and
    background_row_window_px only those read against each pixel's own background."""
    from softgrasp.stages.segment.background import BackgroundSegment

    rng = np.random.default_rng(4)
    clean = sector_image([(30.0, 47.3)]).astype(float)
    empty = sector_image([]).astype(float)
    img, bg = (np.clip(np.rint(a + rng.normal(0, 4, a.shape)), 0, 255).astype(np.uint8) for a in (clean, empty))
    seg_b = BackgroundSegment().segment(img, bg)
    seg_r = segment(img, RednessSegment())

    def ends(seg, background, **kw):
        s = scan_view(seg.mask, seg.score, CAM, CoverageScan(**kw), view=7, image_bgr=img, background_bgr=background)
        return s.theta_s, s.theta_e, s.method

    with_bg = [ends(seg_b, seg_b.background, row_window_px=w) for w in (None, 1.0, 2.0)]
    assert with_bg[0] == with_bg[1] == with_bg[2]
    # a red object: its rows' hue contrast is far above 30 levels, so the default reads them whole ...
    assert ends(seg_b, seg_b.background, background_row_window_px=None) == with_bg[0]
    # ... and the window on every row reads them near their crossing
    assert ends(seg_b, seg_b.background, background_row_window_contrast=None) != with_bg[0]
    no_bg = [ends(seg_r, None, background_row_window_px=w) for w in (None, 1.0)]
    assert no_bg[0] == no_bg[1] != ends(seg_r, None, row_window_px=None)


def _circle_runs(d, seeds: int, *overrides) -> np.ndarray:
    """(seeds, 2): the circle column at n = 36, seeds 0.., run in folder ``d``: each run's hull area over the
    exact-cone hull's, and its mean bearing error (deg)."""
    import json

    from softgrasp.compose import compose_config
    from softgrasp.pipeline import run_pipeline

    out = []
    for seed in range(seeds):
        run_pipeline(compose_config(["object=circle_column", "n=36", f"seed={seed}", "execute=dryrun",
                                     "recording=off", *overrides]), d / f"{len(overrides)}-{seed}", progress=False)
        m = json.loads((d / f"{len(overrides)}-{seed}" / "result.json").read_text())["metrics"]
        out.append((m["area_ratio_vs_exact"], m["bearing_error_mean_deg"]))
    return np.array(out)


@pytest.mark.slow
def test_why_the_window_costs_the_curved_objects_at_noise_paper(tmp_path):
    """docs/method.md: the window's arcs are less wide than whole rows' (noise=none: the hull 0.28 % larger
    than the exact-cone hull against 0.55 %, mean bearing error +0.011° against +0.019°), and noise=paper's
    pose and calibration noise alone (no pixel noise, blur or salt) shrink the circle's hull by ~0.7 %
    (the intersection keeps the innermost of the turned wedges' lines): so the window's hull comes out
    small there (mean 0.995), where whole rows' wide arcs had offset it (0.998)."""
    only_pose = ["noise=paper", "noise.pixel_sigma=0", "noise.blur_sigma_px=0", "noise.salt_pepper=0"]
    whole = "scan.row_window_px=null"
    # (noise=none draws nothing: one seed is every seed)
    none_win = _circle_runs(tmp_path / "nw", 1, "noise=none")
    none_whole = _circle_runs(tmp_path / "nh", 1, "noise=none", whole)
    pose_win = _circle_runs(tmp_path / "pw", 3, *only_pose)
    pose_whole = _circle_runs(tmp_path / "ph", 3, *only_pose, whole)
    assert 1.0 < none_win[:, 0].mean() < none_whole[:, 0].mean() - 0.002
    assert 0.0 < none_win[:, 1].mean() < none_whole[:, 1].mean() - 0.005
    for pose, none in ((pose_win, none_win), (pose_whole, none_whole)):
        assert pose[:, 0].mean() < none[:, 0].mean() - 0.005  # the shrink, whichever scan
    assert pose_win[:, 0].mean() < 0.997 < pose_whole[:, 0].mean()
