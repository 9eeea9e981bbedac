"""``python -m softgrasp bench [--quick] [--out bench.json] [--plot PNG] [--repeats R]``

Times every stage of a run — render, segment, scan, cones, hull, edge filter, grasp
score, execute (MuJoCo), rerun logging — for n = 12, 36, 72 views and images of
640×480 and 1280×1024 (the default camera's fx, fy scaled with the width, the
principal point moved to the new image's centre, so the scan circle grows with the
image), and, in the same run, the baselines of :mod:`softgrasp.baselines`:

* perception on the whole image (the paper's way, and the pipeline's) vs. on the
  crop of the scan curve's band only;
* the polygon intersection vs. 2-D occupancy-grid carving and 3-D voxel carving,
  each at the cell where the grid's exact IoU against the polygon hull first
  reaches 0.99 (so the comparison is at equal accuracy; the voxels' own IoU at that
  cell is reported beside it);
* the vectorised grasp score vs. a plain per-angle Python loop (checked equal).

The stages timed are the run's own objects, built from the composed config by
:func:`~softgrasp.stages.build.build_pipeline` as ``python -m softgrasp run`` builds
them, and called as the pipeline calls them: a view stage ``stage(view)`` on each view
(its result attached for the next), a run stage ``stage(x, ctx)``; the band-only path
hands the same view stages the crop.  Each stage is timed over repeats (per-view
stages: one repeat = one pass over the n views); the table gives the median per run, the spread (interquartile range) and,
for per-view stages, the median per view.  Ratios are between medians measured in
the same process minutes apart, so a shared, noisy machine slows both sides alike.
bench.json is written atomically; --quick (n = 12, 640×480, 3 repeats) is a smoke test.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import math
import os
import platform
import pstats
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np

__all__ = ["main", "run_bench", "format_tables", "STAGE_COLUMNS", "BASELINE_COLUMNS"]

STAGE_COLUMNS = ("stage", "n", "image", "median_ms", "iqr_ms", "per_view_ms", "cpu_ms", "repeats")
BASELINE_COLUMNS = ("comparison", "n", "image", "ours_ms", "baseline_ms", "ratio", "resolution", "accuracy")
POSE = ["object=rect_prism", "object.pose.x_mm=13", "object.pose.y_mm=-8", "object.pose.yaw_deg=17",
        "noise=none"]
IOU_TARGET = 0.99
CELL_LADDER_MM = (2.0, 1.4, 1.0, 0.7, 0.5, 0.35, 0.25, 0.18, 0.125, 0.09, 0.0625)
TARGETS = {"perception_per_view_ms": 0.5, "plan_ms": 10.0, "voxel_ratio": 100.0, "run_s": 3.0, "nbv_choose_ms": 50.0,
           # issue 17
           "sweep_runs_per_s": 5.0, "plan_ms_17": 2.0, "perception_band_ms_17": 0.3, "grid_ratio": 10.0,
           "run_s_17": 1.5}
#: the sweeps the bench times (issue 17): n = 36, execute=dryrun, recording=off, one object turned per run
#: (a new scene each run: no image is the same twice); "before": the whole image with 16 rays in every
#: band pixel, its noise drawn over the whole image, one view rendered at a time, and Hydra composing every
#: job (the path before issue 17), "after": today's
SWEEP_RUNS = 40
SWEEP_BEFORE = ["pipeline.band=whole", "capture.band_rays=all", "noise.draw=image", "capture.render_threads=1"]


# ------------------------------------------------------------------ helpers
def _steady(sweep_dir: Path, started_unix_s: float) -> dict:
    """A sweep's jobs between its fixed costs, from each job's worker.json: ``first_job_s`` (from the command
    to the first job's start: start-up, pre-check, batch check, workers), ``steady_runs_per_s`` (the runs
    after each worker's first, whose caches are cold, over the time from the end of those first jobs to the
    last job's end: what a sweep of thousands of runs approaches) and ``summary_s`` (from the last job's end
    to the command's end)."""
    marks = []
    for f in Path(sweep_dir).glob("*/worker.json"):
        try:
            w = json.loads(f.read_text())
            marks.append((float(w["start_unix_s"]), float(w["end_unix_s"]), w.get("pid")))
        except (OSError, ValueError, KeyError):
            continue
    if len(marks) < 2:
        return {}
    first_end: dict = {}
    for s, e, pid in sorted(marks):
        first_end.setdefault(pid, e)
    t_first, t_last = max(first_end.values()), max(e for _, e, _ in marks)
    later = [m for m in marks if m[0] >= t_first - 1e-6]
    return {"first_job_s": min(s for s, _, _ in marks) - started_unix_s,
            "steady_runs_per_s": len(later) / (t_last - t_first) if t_last > t_first and later else float("nan"),
            "summary_s": time.time() - t_last}


def _compose(overrides: list[str]):
    from softgrasp.compose import compose_config

    return compose_config(overrides)


def _ms(t0: float) -> float:
    return 1e3 * (time.perf_counter() - t0)


def _stats(samples: list[float]) -> dict:
    a = np.asarray(samples, float)
    q1, med, q3 = (float(v) for v in np.percentile(a, [25, 50, 75]))
    return {"median_ms": med, "iqr_ms": q3 - q1, "q1_ms": q1, "q3_ms": q3, "repeats": len(a)}


def _cpu_ms(c0: float) -> float:
    return 1e3 * (time.process_time() - c0)


def _repeat(fn, repeats: int, warmup: int = 1) -> tuple[list[float], object, list[float]]:
    """Wall-clock samples (ms), the last result, and the process CPU time of each repeat (ms)."""
    out = None
    for _ in range(warmup):
        out = fn()
    samples, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        samples.append(_ms(t0))
        cpu.append(_cpu_ms(c0))
    return samples, out, cpu


def _size_str(cam) -> str:
    return f"{cam.width}x{cam.height}"


def scaled_camera(cam, width: int, height: int):
    """The default camera for another image size: fx, fy × (width / 640), centre moved with the image."""
    sx, sy = width / cam.width, height / cam.height
    return cam.with_changes(width=width, height=height, fx=cam.fx * sx, fy=cam.fy * sx,
                            cx=(cam.cx + 0.5) * sx - 0.5, cy=(cam.cy + 0.5) * sy - 0.5)


def _tot(*samples: list[float]) -> list[float]:
    """Repeat-by-repeat sums of several stages' samples (a pipeline segment's cost per repeat)."""
    return [sum(v) for v in zip(*samples)]


# ------------------------------------------------------- the run's stages
ROWS = {"segment": "segment", "scan": "scan", "cones": "cones", "hull": "hull", "edges": "edge filter",
        "grasp": "grasp score", "execute": "execute (MuJoCo)"}  # pipeline.stages key -> the table's row
VIEW_KEYS = ("segment", "scan", "cones")


def build_stages(cfg, ctx) -> dict:
    """The run's stage objects by their ``pipeline.stages`` key, built as a run builds them.

    :func:`~softgrasp.stages.build.build_pipeline` also fills ``ctx`` as for a run: the scene
    object and the hand (the execute stage, whose geometry the grasp stage checks its lines with).
    """
    from softgrasp.errors import ConfigError
    from softgrasp.stages.build import build_pipeline

    steps = build_pipeline(cfg, ctx)
    flat = [s for step in steps for s in (step if isinstance(step, list) else [step])]
    built = dict(zip((str(e) for e in cfg.pipeline.stages), flat))
    missing = [k for k in (*ROWS, "metrics") if k not in built]
    if missing:
        raise ConfigError("pipeline.stages", f"the bench times the stages {list(ROWS)}; missing {missing}")
    return built


def _views(images, poses, cam) -> list:
    """Fresh views as the capture hands them to the view stages (the rig's pose, the camera model)."""
    from softgrasp.stages.base import View

    return [View(index=i, image=img, pose=p, camera=cam, planned=p) for i, (img, p) in enumerate(zip(images, poses))]


def _time_pass(stages: list, views: list, prepare=None) -> tuple[list[float], list[float], list]:
    """One pass of the view stages over ``views``, each called as the pipeline calls it
    (``stage(view)``, the result attached to the view for the next).

    Returns each stage's summed wall and CPU time (ms) and the views with their results.
    ``prepare`` turns a view into the one the stages see (the band-only path's crop); its
    time counts to the first stage's, as it did when the crop was a slice before ``segment``.
    """
    wall, cpu, out = [0.0] * len(stages), [0.0] * len(stages), []
    for view in views:
        t0, c0 = time.perf_counter(), time.process_time()
        v = view if prepare is None else prepare(view)
        for k, st in enumerate(stages):
            r = st(v)
            t1, c1 = time.perf_counter(), time.process_time()
            wall[k] += 1e3 * (t1 - t0)
            cpu[k] += 1e3 * (c1 - c0)
            v.attach(r)
            t0, c0 = time.perf_counter(), time.process_time()
        v.status = "used"
        out.append(v)
    return wall, cpu, out


def _time_stages(stages: list, views: list, prepare=None) -> tuple[list[float], list[float], list]:
    """One pass of the view stages over ``views`` as the pipeline's band path runs them
    (:func:`~softgrasp.stages.base.run_together`: one stage at a time over all the views, the scan
    and the cones in one call each).

    Returns each stage's wall and CPU time (ms) and the views with their results; ``prepare``'s time
    counts to the first stage's, as in :func:`_time_pass`.
    """
    import contextlib

    from softgrasp.stages.base import run_together

    wall, cpu = [0.0] * len(stages), [0.0] * len(stages)
    t0, c0 = time.perf_counter(), time.process_time()
    out = [view if prepare is None else prepare(view) for view in views]

    @contextlib.contextmanager
    def timed(k, _):
        nonlocal t0, c0
        if k:
            t0, c0 = time.perf_counter(), time.process_time()
        yield
        wall[k] += 1e3 * (time.perf_counter() - t0)
        cpu[k] += 1e3 * (time.process_time() - c0)

    run_together(stages, out, timed)
    return wall, cpu, out


def _silhouettes(views: list):
    """What the pipeline hands the hull after the view stages (every view used)."""
    from softgrasp.stages.cones import Silhouettes

    return Silhouettes(views=views, cones=[v.cone for v in views], n_captured=len(views))


def _render_views(cam, obj, poses, noise, on_view=None) -> list[np.ndarray]:
    """The simulator's image of each pose (noise applied as the sim rig does); ``on_view(ms, cpu_ms)``
    gets each render's time."""
    from softgrasp.hardware.sim.render import Scene, render_view
    from softgrasp.hardware.sim.rig import apply_image_noise

    scene, rng, images = Scene(obj), np.random.default_rng(0), []
    for p in poses:
        t0, c0 = time.perf_counter(), time.process_time()
        img = render_view(cam, scene, p.as_tuple())
        if on_view is not None:
            on_view(_ms(t0), _cpu_ms(c0))
        images.append(apply_image_noise(img, noise, rng))
    return images


def _voxel_layers(z: float, cell: float, height_mm: float, slab: int) -> tuple[np.ndarray, np.ndarray]:
    """(every layer of the volume, the ``slab`` layers timed): z from the table to the object's top,
    one layer exactly in the grasp plane; the timed ones spread evenly over the height, the grasp
    plane's among them (layers are carved independently: their mean cost × the count is the volume's)."""
    lv = np.arange(math.ceil(-z / cell), math.floor((height_mm - z) / cell) + 1)
    levels = z + cell * lv
    mid = int(np.flatnonzero(lv == 0)[0])
    k = min(slab, len(levels))
    pick = sorted(set(np.linspace(0, len(levels) - 1, k).round().astype(int).tolist()) | {mid})
    return levels, levels[pick]


# --------------------------------------------------------------- the bench
class _Bench:
    def __init__(self, quick: bool, repeats: int | None, log=print):
        from softgrasp.pipeline import build_camera
        from softgrasp.stages.base import RunContext

        self.quick = quick
        self.R = repeats or (3 if quick else 7)  # cheap stages get 3R
        self.R_slow = 3  # passes over all views, carving, loops, MuJoCo, logging
        self.ns = (12,) if quick else (12, 36, 72)
        self.sizes = ((640, 480),) if quick else ((640, 480), (1280, 1024))
        self.voxel_slab = 2 if quick else 8
        self.stages: list[dict] = []
        self.baselines: list[dict] = []
        self.saved: dict = {}  # (n, image) -> the Silhouettes the hull was built from, for the profiles
        self.voxel_full = False
        self.voxel_check: dict | None = None
        self.log = log
        self.cfg = cfg = _compose(POSE)
        self.ctx = RunContext(camera=build_camera(cfg), z_mm=float(cfg.capture.grasp_plane_z_mm), seed=int(cfg.seed),
                              capture=cfg.capture, progress=False)
        self.built = build_stages(cfg, self.ctx)
        self.ctx.truth = self.ctx.scene_object  # what the sim rig reports after the capture
        self.view_stages = [self.built[k] for k in VIEW_KEYS]

    def add(self, stage: str, n: int, image: str, samples: list[float], per_view: bool,
            cpu: list[float] | None = None, **extra) -> dict:
        row = {"stage": stage, "n": n, "image": image, **_stats(samples)}
        row["per_view_ms"] = row["median_ms"] / n if per_view else None
        row["cpu_ms"] = float(np.median(cpu)) if cpu else None
        row.update(extra)
        self.stages.append(row)
        return row

    def compare(self, comparison: str, n: int, image: str, ours: str, ours_ms: float, baseline: str,
                baseline_ms: float, resolution: str, accuracy: str, **extra) -> dict:
        row = {"comparison": comparison, "n": n, "image": image, "ours": ours, "ours_ms": ours_ms,
               "baseline": baseline, "baseline_ms": baseline_ms,
               "ratio": baseline_ms / ours_ms if ours_ms > 0 else float("nan"),
               "resolution": resolution, "accuracy": accuracy, **extra}
        self.baselines.append(row)
        return row

    # ------------------------------------------------------------ per size
    def run_size(self, width: int, height: int) -> None:
        """Render the largest n's views once at this image size; each n takes every (nmax/n)-th."""
        from softgrasp.baselines.band import band_crop
        from softgrasp.hardware.sim.render import Scene, render_view
        from softgrasp.hardware.sim.rig import circle_poses
        from softgrasp.pipeline import build_camera

        cfg, ctx = self.cfg, self.ctx
        cam = scaled_camera(build_camera(cfg), width, height)
        ctx.camera = cam
        size, obj, z, nmax = _size_str(cam), ctx.scene_object, ctx.z_mm, max(self.ns)
        poses = circle_poses(cfg.capture.path, nmax, z)
        self.log(f"bench: {size}: rendering {nmax} views")
        t0 = time.perf_counter()
        render_view(cam, Scene(obj), poses[0].as_tuple())
        self.add("render setup (rays, once)", 1, size, [_ms(t0)], False)
        render_ms, render_cpu = [], []
        images = _render_views(cam, obj, poses, cfg.noise,
                               on_view=lambda ms, cpu: (render_ms.append(ms), render_cpu.append(cpu)))
        crop = band_crop(cam, self.built["scan"], self.built["segment"])
        for n in self.ns:
            idx = list(range(0, nmax, nmax // n))
            self._render_row(n, size, [render_ms[i] for i in idx], [render_cpu[i] for i in idx])
            self.run_n(cam, [images[i] for i in idx], [poses[i] for i in idx], crop, n, size)

    def mujoco_render(self, views: int = 5) -> None:
        """capture=mujoco's cost a view (ten renders + the resample), with and without the background
        pass, beside the project's ray caster on the same poses (640x480)."""
        from softgrasp.compose import compose_config
        from softgrasp.hardware.mujoco.rig import MujocoRig
        from softgrasp.hardware.sim.rig import SimRig
        from softgrasp.objects import build_object
        from softgrasp.pipeline import build_camera

        cfg = compose_config([*POSE, "capture=mujoco"])
        cam, obj = build_camera(cfg), build_object(cfg.object)
        self.log(f"bench: capture=mujoco: {views} views")
        rows = {}
        for name, rig_cls in (("sim", SimRig), ("mujoco", MujocoRig)):
            rig = rig_cls(cfg.capture, cam, obj, cfg.noise, 0)
            with rig:
                poses = [p.as_tuple() for p in rig.planned_poses(views)]
                t0 = time.perf_counter()
                rig.render(poses[0])
                setup = _ms(t0)
                per, bg = [], []
                for p in poses[1:]:
                    t0 = time.perf_counter()
                    rig.render(p)
                    per.append(_ms(t0))
                    t0 = time.perf_counter()
                    rig.render(p, empty=True)
                    bg.append(_ms(t0))
            rows[name] = per
            label = "render (capture=sim, ray caster)" if name == "sim" else "render (capture=mujoco, cube map)"
            self.add(label, 1, "640x480", per, True, note=f"first view (set-up) {setup:.0f} ms")
            self.add(label.replace("render", "render + background pass"), 1, "640x480", _tot(per, bg), True)
        self.compare("renderer", 1, "640x480", "capture=sim", float(np.median(rows["sim"])), "capture=mujoco",
                     float(np.median(rows["mujoco"])), "16 rays a pixel in the band", "IoU vs exact: README")

    def _render_row(self, n: int, size: str, per: list[float], cpu: list[float]) -> None:
        """render: each view once; a run's cost is n × the per-view median, its spread n × IQR."""
        st = _stats(per)
        self.stages.append({"stage": "render", "n": n, "image": size, "median_ms": n * st["median_ms"],
                            "iqr_ms": n * st["iqr_ms"], "q1_ms": n * st["q1_ms"], "q3_ms": n * st["q3_ms"],
                            "repeats": len(per), "per_view_ms": st["median_ms"],
                            "cpu_ms": n * float(np.median(cpu)),
                            "note": "per-view samples (each view rendered once), scaled by n"})

    def run_n(self, cam, images, poses, crop, n: int, size: str) -> None:
        """Every measurement of one (n, image size): the stages in the pipeline's order, each
        beside its baselines."""
        self.log(f"bench: {size} n={n}: perception")
        views = self.perception(cam, images, poses, crop, n, size)
        sil = _silhouettes(views)
        self.saved[(n, size)] = sil
        hull, edges, grasp, hull_ms = self.planning(sil, n, size)
        self.next_best_view(edges, grasp, poses, n, size)
        self.log(f"bench: {size} n={n}: carving baselines")
        self.carving(cam, views, hull, hull_ms, n, size)
        self.log(f"bench: {size} n={n}: execute and logging")
        ex = self.execute(grasp, n, size)
        self.recording(views, [sil, hull, edges, grasp, ex], n, size)

    # ---------------------------------------------------------- perception
    def perception(self, cam, images, poses, crop, n: int, size: str) -> list:
        """The view stages on the whole image (the pipeline's way) and on the band only; the views
        of the last whole-image pass, with their results."""
        full, band, views, band_views = self._perception_passes(cam, images, poses, crop)
        (seg_s, scan_s, cone_s), (seg_c, scan_c, cone_c) = full
        (bseg_s, bscan_s, bcone_s), (bseg_c, bscan_c, bcone_c) = band
        self.add("segment", n, size, seg_s, True, seg_c)
        self.add("scan", n, size, scan_s, True, scan_c)
        self.add("cones", n, size, cone_s, True, cone_c)
        full_s = _tot(seg_s, scan_s, cone_s)
        self.add("perception (segment+scan+cones)", n, size, full_s, True, _tot(seg_c, scan_c, cone_c))
        self.add("segment, band only (baseline)", n, size, bseg_s, True, bseg_c, crop_fraction=crop.fraction)
        self.add("scan, band only (baseline)", n, size, bscan_s, True, bscan_c)
        band_s = _tot(bseg_s, bscan_s, bcone_s)
        self.add("perception, band only (baseline)", n, size, band_s, True, _tot(bseg_c, bscan_c, bcone_c),
                 crop_fraction=crop.fraction)
        dth = max(max(abs(a.scan.theta_s - b.scan.theta_s), abs(a.scan.theta_e - b.scan.theta_e))
                  for a, b in zip(views, band_views))
        self.compare("perception: whole image vs band only", n, size, "whole image", float(np.median(full_s)),
                     "band crop", float(np.median(band_s)),
                     f"crop {crop.x1 - crop.x0}x{crop.y1 - crop.y0} px ({100 * crop.fraction:.1f}% of the image)",
                     f"max |Δθ| {np.rad2deg(dth):.1e}°", note="ratio < 1: the band-only path is faster")
        self.compare("segment: whole image vs band only", n, size, "whole image", float(np.median(seg_s)),
                     "band crop", float(np.median(bseg_s)), f"{100 * crop.fraction:.1f}% of the pixels",
                     "same mask on the band")
        return views

    def _perception_passes(self, cam, images, poses, crop):
        """R_slow passes (after one that warms the caches), each over the whole images (view by view,
        as a recorded run streams them) and then over their band crops (stage by stage, the scan of
        all the views in one call, as the band path runs them): per path, per view stage, the
        samples (wall, CPU; ms per pass); and the views of the last pass of each path."""
        from softgrasp.baselines.band import band_view

        stages, k = self.view_stages, len(self.view_stages)
        wall = {p: [[] for _ in range(k)] for p in ("full", "band")}
        cpu = {p: [[] for _ in range(k)] for p in ("full", "band")}
        views = band_views = None
        for r in range(self.R_slow + 1):
            fw, fc, views = _time_pass(stages, _views(images, poses, cam), None)
            bw, bc, band_views = _time_stages(stages, _views(images, poses, cam), lambda v: band_view(v, crop))
            if not r:
                continue
            for path, w, c in (("full", fw, fc), ("band", bw, bc)):
                for j in range(k):
                    wall[path][j].append(w[j])
                    cpu[path][j].append(c[j])
        return (wall["full"], cpu["full"]), (wall["band"], cpu["band"]), views, band_views

    # ------------------------------------------------------------ planning
    def planning(self, sil, n: int, size: str):
        """hull → edges → grasp, each the run's stage called as the pipeline calls it (``stage(x, ctx)``);
        then the grasp criterion's per-angle-loop baseline.  Returns the results and the hull's samples."""
        ctx, R3 = self.ctx, 3 * self.R
        hull_st, edges_st, grasp_st = (self.built[k] for k in ("hull", "edges", "grasp"))
        hull_s, hull, hull_c = _repeat(lambda: hull_st(sil, ctx), R3)
        self.add(ROWS["hull"], n, size, hull_s, False, hull_c)
        ef_s, edges, ef_c = _repeat(lambda: edges_st(hull, ctx), R3)
        self.add(ROWS["edges"], n, size, ef_s, False, ef_c)
        gs_s, grasp, gs_c = _repeat(lambda: grasp_st(edges, ctx), R3)
        self.add(ROWS["grasp"], n, size, gs_s, False, gs_c)
        self.add("plan (hull+edge filter+grasp score)", n, size, _tot(hull_s, ef_s, gs_s), False,
                 _tot(hull_c, ef_c, gs_c))
        self._grasp_loop(edges, grasp, gs_s, n, size)
        return hull, edges, grasp, hull_s

    def next_best_view(self, edges, grasp, poses, n: int, size: str) -> None:
        """capture.policy=nbv's two costs between arm moves, on this run's hull with its n poses as the
        candidates: choosing the next view (the inner bound, then every candidate's score) and the
        decision bound (the chosen grasp on every bound shape: the stop test)."""
        from softgrasp.stages import nbv

        H = np.asarray(edges.hull.vertices, float)
        tol = float(edges.line_tol_mm or 0.3)
        apex = np.array([[p.x_mm, p.y_mm] for p in poses], float)
        g = grasp.choice

        def choose():
            inner = nbv.inner_bound(H, edges.hull.lines, tol, sure=edges.real_points)
            sc = nbv.score_candidates(apex, H, inner, g.contacts, nbv.undecided_vertices(H, edges.evidence))
            return inner, int(np.argmax(sc))

        ch_s, (inner, _), ch_c = _repeat(choose, 3 * self.R)
        self.add("nbv: choose a view (inner bound + score every candidate)", n, size, ch_s, False, ch_c)
        b_s, _, b_c = _repeat(lambda: nbv.decision_bound(g, H, edges.is_real, inner, grasp.criterion, 1.0, 0.01,
                                                              nbv.undecided_corners(len(H), edges.evidence, vertices=H)),
                              self.R)
        self.add("nbv: decision bound (stop test)", n, size, b_s, False, b_c)
        self.compare("nbv: choose a view vs the 50 ms between arm moves", n, size, "choose a view",
                     float(np.median(ch_s)), "target", TARGETS["nbv_choose_ms"], f"{n} candidates",
                     f"decision bound {float(np.median(b_s)):.1f} ms")

    def _grasp_loop(self, edges, grasp, gs_s: list[float], n: int, size: str) -> None:
        """The grasp criterion one angle at a time in plain Python, on the same hull, checked equal."""
        from softgrasp.baselines.grasp_loop import score_grasp_loop

        crit, hull, g = grasp.criterion, edges.hull, grasp.choice
        loop_s, gl, loop_c = _repeat(lambda: score_grasp_loop(hull.vertices, edges.is_real, float(crit.k1),
                                                              float(crit.k2), crit, centroid=hull.centroid,
                                                              face_normals=edges.face_normals),
                                     self.R_slow, warmup=0)
        self.add("grasp score, per-angle loop (baseline)", n, size, loop_s, False, loop_c)
        self.compare("grasp score: vectorised vs per-angle loop", n, size, "score_grasp", float(np.median(gs_s)),
                     "Python loop", float(np.median(loop_s)), f"grid {int(crit.grid)} + 2×201 + vertices",
                     f"|ΔJ| {abs(gl['J'] - g.J):.1e}, |Δθ| {abs(gl['theta_deg'] - g.theta_deg):.1e}°")

    # ------------------------------------------------------------- carving
    def carving(self, cam, views, hull, hull_ms: list[float], n: int, size: str) -> None:
        """The polygon hull against 2-D grid and 3-D voxel carving at the cell where the grid first
        reaches the IoU target against the polygon (equal accuracy)."""
        cones = [v.cone for v in views]
        grid, cell = self._grid_carving(cones, hull, hull_ms, n, size)
        self._voxel_carving(cam, views, hull, hull_ms, grid, cell, n, size)

    def _grid_carving(self, cones, hull, hull_ms: list[float], n: int, size: str):
        from softgrasp.baselines.carving import carve_grid_2d, grid_iou, make_grid

        poly = hull.polygon
        cell, iou = None, 0.0
        for c in CELL_LADDER_MM:
            grid = make_grid(poly.bounds, c)
            iou = grid_iou(carve_grid_2d(cones, grid), grid, poly)
            cell = c
            if iou >= IOU_TARGET:
                break
        grid = make_grid(poly.bounds, cell)
        g2_s, _, g2_c = _repeat(lambda: carve_grid_2d(cones, grid), self.R)
        self.add("2-D grid carving (baseline)", n, size, g2_s, False, g2_c, cell_mm=cell, cells=grid.nx * grid.ny)
        self.compare("hull: polygon vs 2-D grid carving", n, size, "visual_hull", float(np.median(hull_ms)),
                     "grid carving", float(np.median(g2_s)),
                     f"cell {cell} mm ({grid.nx}x{grid.ny})", f"IoU vs polygon {iou:.4f}", cell_mm=cell,
                     iou_vs_polygon=iou)
        return grid, cell

    def _voxel_carving(self, cam, views, hull, hull_ms: list[float], grid, cell: float, n: int, size: str) -> None:
        from softgrasp.baselines.carving import carve_voxels_3d, grid_iou, make_grid, silhouette

        poly, z, obj = hull.polygon, self.ctx.z_mm, self.ctx.scene_object
        sils = [silhouette(v.segmentation.score, v.segmentation.mask, v.pose.as_tuple()) for v in views]
        levels, slab = _voxel_layers(z, cell, float(obj.height_mm), self.voxel_slab)
        vx_s, occ, vx_c = _repeat(lambda: carve_voxels_3d(sils, cam, grid, slab), self.R_slow, warmup=0)
        v_iou = grid_iou(occ[int(np.flatnonzero(slab == z)[0])], grid, poly)
        finer = make_grid(poly.bounds, cell / 2)
        v_iou_fine = grid_iou(carve_voxels_3d(sils, cam, finer, np.array([z]))[0], finer, poly)
        scale = len(levels) / len(slab)
        vox_full = [v * scale for v in vx_s]
        self.add("3-D voxel carving (baseline)", n, size, vox_full, False, [v * scale for v in vx_c], cell_mm=cell,
                 voxels=grid.nx * grid.ny * len(levels), slab_layers=len(slab), layers=len(levels),
                 note=f"timed on {len(slab)} of {len(levels)} layers, scaled by the layer count")
        self.compare("hull: polygon vs 3-D voxel carving", n, size, "visual_hull", float(np.median(hull_ms)),
                     "voxel carving", float(np.median(vox_full)),
                     f"cell {cell} mm, {grid.nx}x{grid.ny}x{len(levels)} voxels",
                     f"grasp-plane IoU vs polygon {v_iou:.4f} ({v_iou_fine:.4f} at {cell / 2:g} mm)",
                     cell_mm=cell, iou_vs_polygon=v_iou, iou_vs_polygon_half_cell=v_iou_fine,
                     extrapolated_from_layers=len(slab))
        if self.voxel_full and n == 36 and size == "640x480":
            self.log(f"bench: {size} n={n}: the whole voxel volume once ({len(levels)} layers)")
            t0 = time.perf_counter()
            full_occ = carve_voxels_3d(sils, cam, grid, levels)
            self.voxel_check = {"n": n, "image": size, "layers": len(levels), "measured_ms": _ms(t0),
                                "extrapolated_ms": float(np.median(vox_full)),
                                "occupied_voxels": int(full_occ.sum())}
        self.compare("hull: polygon vs one voxel layer (grasp plane)", n, size, "visual_hull",
                     float(np.median(hull_ms)), "voxel layer", float(np.median([v / len(slab) for v in vx_s])),
                     f"cell {cell} mm, {grid.nx}x{grid.ny} voxels", f"IoU vs polygon {v_iou:.4f}")

    # ---------------------------------------------------- execute, logging
    def execute(self, grasp, n: int, size: str):
        """The run's execute stage (MuJoCo on the true object) on the chosen grasp."""
        ex_st = self.built["execute"]
        ex_s, ex, ex_c = _repeat(lambda: ex_st(grasp, self.ctx), self.R_slow, warmup=0)
        self.add(ROWS["execute"], n, size, ex_s, False, ex_c, success=bool(ex.outcome.get("success")))
        return ex

    def recording(self, views: list, results: list, n: int, size: str) -> None:
        """A run's recording, logged as the pipeline logs it (``log_result`` of each view and each
        stage's result, the metrics' truth among them), from opening the file to closing it."""
        from softgrasp.viz.recording import RunRecorder, log_result

        ctx = self.ctx
        metrics = self.built["metrics"](results[-1], ctx)  # untimed: only its truth is logged
        results = results + ([metrics] if metrics is not None else [])
        out, cpu = [], []
        with tempfile.TemporaryDirectory(prefix="softgrasp-bench-") as d:
            for r in range(self.R_slow):
                path = Path(d) / f"run{r}.rrd"
                t0, c0 = time.perf_counter(), time.process_time()
                rec = RunRecorder(path, uuid.uuid4().hex, enabled=True, images=True)
                for v in views:
                    log_result(v, rec, ctx)
                for y in results:
                    log_result(y, rec, ctx)
                rec.close()
                out.append(_ms(t0))
                cpu.append(_cpu_ms(c0))
                path.unlink(missing_ok=True)
        self.add("rerun logging", n, size, out, False, cpu)

    # ---------------------------------------------------------------- sweeps (issue 17)
    def per_run_band(self, repeats: int = 5) -> None:
        """One run of n = 36 with recording=off, in this process, warm: the band path against the whole
        image (the same renderer) and against the path before issue 17 (whole image, 16 rays in every
        band pixel); per stage, and the largest difference of any number in result.json band vs whole."""
        from softgrasp.pipeline import run_pipeline

        n = 12 if self.quick else 36
        modes = {"band": [], "whole": ["pipeline.band=whole"], "before": SWEEP_BEFORE}
        per: dict = {m: [] for m in modes}
        res: dict = {}
        with tempfile.TemporaryDirectory(prefix="softgrasp-bench-band-") as d:
            for r in range(1 + (1 if self.quick else repeats)):  # the first pass warms the caches
                for m, extra in modes.items():
                    cfg = _compose(POSE + [f"n={n}", "execute=dryrun", "recording=off",
                                           f"object.pose.yaw_deg={17 + r}", *extra])
                    t0 = time.perf_counter()
                    out = run_pipeline(cfg, Path(d) / f"{m}{r}", progress=False)
                    if r:
                        per[m].append({**out["timings_ms"], "wall": _ms(t0)})
                    res[m] = json.loads((Path(d) / f"{m}{r}" / "result.json").read_text())
        diff = _max_number_diff(res["band"], res["whole"])
        med = {m: {k: float(np.median([t.get(k, 0.0) for t in v])) for k in v[0]} for m, v in per.items()}
        self.run_band = {"n": n, "median_ms": med, "band_vs_whole_max_abs_diff": diff}
        for m in ("whole", "before"):
            self.compare(f"run, recording=off: band path vs {m}", n, "640x480", "band path",
                         med["band"]["total"], m, med[m]["total"], "one run after start-up, ms",
                         f"band vs whole: every number of result.json within {diff:.1e}")
        for stage in ("capture", "segment", "scan_circle"):
            self.compare(f"{stage}, recording=off: band path vs before", n, "640x480", "band path",
                         med["band"].get(stage, 0.0), "before", med["before"].get(stage, 0.0), "ms a run", "")

    def sweep_throughput(self) -> None:
        """Sweeps of SWEEP_RUNS runs on every core (hydra/launcher=cores), wall clock from the command to
        its end (start-up, the batch check, the jobs, the summary): before and after, and with MuJoCo."""
        n_runs = SWEEP_RUNS
        rows = {}
        cases = {"before": (SWEEP_BEFORE + ["execute=dryrun"], {"SOFTGRASP_COMPOSE_CACHE": "0"}, n_runs),
                 "after": (["execute=dryrun"], {}, n_runs),
                 "after, execute=mujoco": (["execute=mujoco"], {}, n_runs // 2)}
        with tempfile.TemporaryDirectory(prefix="softgrasp-bench-sweep-") as d:
            for name, (extra, env, k) in cases.items():
                out = Path(d) / name.replace(" ", "_").replace(",", "").replace("=", "_")
                cmd = [sys.executable, "-m", "softgrasp", "run", "--multirun", "hydra/launcher=cores", *POSE[:-2],
                       "n=36", "recording=off", *extra, f"object.pose.yaw_deg=range(0,{k})", f"hydra.sweep.dir={out}"]
                self.log(f"bench: sweep {name}: {k} runs")
                t0 = time.perf_counter()
                p = subprocess.run(cmd, capture_output=True, text=True, timeout=1800,
                                   env={**os.environ, "PYTHONUNBUFFERED": "1", **env})
                wall = time.perf_counter() - t0
                ok = sum(1 for f in out.glob("*/result.json") if json.loads(f.read_text()).get("status") == "ok")
                rows[name] = {"runs": k, "ok": ok, "wall_s": wall, "runs_per_s": k / wall, "exit_code": p.returncode,
                              "cores": os.cpu_count(), **_steady(out, time.time() - wall)}
        self.sweeps = rows
        self.compare("sweep throughput (runs/s): after vs before", 36, "640x480", "after",
                     1.0 / rows["after"]["runs_per_s"], "before", 1.0 / rows["before"]["runs_per_s"],
                     "s per run of the whole sweep (wall / runs)", f"{n_runs} runs, hydra/launcher=cores")

    # ---------------------------------------------------------------- runs
    def run_runs(self) -> dict:
        """Whole runs (n = 36, 640×480, recording on, execute=mujoco): in-process and from the CLI."""
        from softgrasp.pipeline import run_pipeline

        n = 12 if self.quick else 36
        cfg = _compose(POSE + [f"n={n}"])
        out: dict = {"n": n, "image": "640x480"}
        with tempfile.TemporaryDirectory(prefix="softgrasp-bench-run-") as d:
            totals, timings, cpu = [], [], []
            try:
                for r in range(1 if self.quick else self.R_slow):
                    t0, c0 = time.perf_counter(), time.process_time()
                    res = run_pipeline(cfg, Path(d) / f"in{r}", progress=False)
                    totals.append(_ms(t0))
                    cpu.append(1e3 * (time.process_time() - c0))
                    timings.append(dict(res["timings_ms"]))
                out["in_process"] = {**_stats(totals), "cpu_ms": float(np.median(cpu)), "timings_ms": timings[-1],
                                     "status": res["status"],
                                     "note": "caches already warm (after the stage timings); cpu_ms: this "
                                             "process's CPU time (all threads), less sensitive to a loaded machine"}
            except Exception as e:  # noqa: BLE001 - a broken run is a finding, not the bench's end
                out["in_process"] = {"median_ms": float("nan"), "status": "failed",
                                     "error": f"{type(e).__name__}: {e}"}
            if not self.quick:
                cmd = [sys.executable, "-m", "softgrasp", "run", *POSE, f"n={n}", f"hydra.run.dir={d}/cli"]
                import resource

                ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                t0 = time.perf_counter()
                p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
                wall = _ms(t0)
                ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                cli: dict = {"wall_ms": wall, "exit_code": p.returncode,
                             "cpu_ms": 1e3 * (ru1.ru_utime - ru0.ru_utime + ru1.ru_stime - ru0.ru_stime)}
                try:
                    r = json.loads((Path(d) / "cli" / "result.json").read_text())
                    cli.update(total_ms=r["timings_ms"]["total"], startup_ms=wall - r["timings_ms"]["total"],
                               timings_ms=r["timings_ms"], status=r["status"])
                except (OSError, ValueError, KeyError) as e:
                    cli["error"] = f"{type(e).__name__}: {e}; stderr: {p.stderr.strip()[-300:]}"
                out["cli"] = cli
        return out

    def slices_cost(self) -> None:
        """Views at several heights (issue 15): a frustum at 1 height and at 3, n views each, recording off,
        execute=dryrun, in the same process.  Per view, the view stages (capture, segment, scan, cones);
        per slice, the run stages (hull, checks, edge filter, grasp score, metrics).  Ratios near 1: a
        slice costs what its views cost, with no set-up per height beyond the camera's rays (cached)."""
        from softgrasp.pipeline import run_pipeline

        n = 12 if self.quick else 24
        view_keys = ("capture", "segment", "scan_circle", "cones")
        slice_keys = ("hull", "checks", "edge_filter", "grasp_score", "metrics")
        per: dict = {}
        with tempfile.TemporaryDirectory(prefix="softgrasp-bench-slices-") as d:
            for heights in ("[60]", "[30,60,90]"):
                k = heights.count(",") + 1
                cfg = _compose(["object=frustum", f"capture.heights_mm={heights}", f"n={n}", "execute=dryrun",
                                "recording.enabled=false", "recording.plots=false"])
                run_pipeline(cfg, Path(d) / "warm", progress=False)  # the camera's rays, once per process
                view_ms, slice_ms = [], []
                for r in range(1 if self.quick else self.R_slow):
                    t = run_pipeline(cfg, Path(d) / f"h{k}_{r}", progress=False)["timings_ms"]
                    view_ms.append(sum(t.get(s, 0.0) for s in view_keys) / (n * k))
                    slice_ms.append(sum(t.get(s, 0.0) for s in slice_keys) / k)
                per[k] = (float(np.median(view_ms)), float(np.median(slice_ms)))
        (v1, s1), (v3, s3) = per[1], per[3]
        self.compare("slices: per view, 1 height vs 3", n, "640x480", f"3 heights ({3 * n} views)", v3,
                     f"1 height ({n} views)", v1, "capture + segment + scan + cones, ms a view", "frustum, noise=none")
        self.compare("slices: per slice, 1 height vs 3", n, "640x480", "each of 3 slices", s3, "the one slice", s1,
                     "hull + checks + edge filter + grasp score + metrics, ms a slice", "frustum, noise=none")

    # ------------------------------------------------------------ profiles
    def profile_perception(self, n: int = 36) -> list[dict]:
        """cProfile of one pass of the run's view stages (segment, scan, cones) over n views at 640×480."""
        from softgrasp.baselines.band import perceive
        from softgrasp.hardware.sim.rig import circle_poses
        from softgrasp.pipeline import build_camera

        cfg = self.cfg
        cam = build_camera(cfg)
        poses = circle_poses(cfg.capture.path, n, self.ctx.z_mm)
        imgs = _render_views(cam, self.ctx.scene_object, poses, cfg.noise)
        self.ctx.camera = cam

        def one_pass():
            for v in _views(imgs, poses, cam):
                perceive(v, self.view_stages)

        one_pass()
        return _profile(one_pass, per=n)

    def profile_plan(self, n: int = 36, image: str = "640x480", loops: int = 30) -> list[dict]:
        """cProfile of the run's hull, edges and grasp stages, per call."""
        sil, ctx = self.saved[(n, image)], self.ctx
        hull_st, edges_st, grasp_st = (self.built[k] for k in ("hull", "edges", "grasp"))

        def plan():
            for _ in range(loops):
                grasp_st(edges_st(hull_st(sil, ctx), ctx), ctx)

        return _profile(plan, per=loops)

    def profile_run(self, n: int = 36) -> list[dict]:
        """cProfile of one whole run (in-process, warm): softgrasp's functions by cumulative time."""
        from softgrasp.pipeline import run_pipeline

        cfg = _compose(POSE + [f"n={n}"])
        with tempfile.TemporaryDirectory(prefix="softgrasp-bench-prof-") as d:
            return _profile(lambda: run_pipeline(cfg, Path(d), progress=False), sort="cumtime", top=20,
                            only=("softgrasp", "matplotlib/pyplot", "rerun/"))

def _profile(fn, per: int = 1, top: int = 12, sort: str = "tottime", only: tuple[str, ...] | None = None) -> list[dict]:
    pr = cProfile.Profile()
    pr.enable()
    fn()
    pr.disable()
    st = pstats.Stats(pr, stream=io.StringIO())
    rows = []
    for (file, line, func), (cc, nc, tt, ct, _) in st.stats.items():
        if only is not None and not any(o in file for o in only):
            continue
        rows.append({"function": f"{Path(file).name}:{line}({func})", "calls": nc / per,
                     "tottime_ms": 1e3 * tt / per, "cumtime_ms": 1e3 * ct / per})
    rows.sort(key=lambda r: -r[f"{sort}_ms"])
    return rows[:top]


def _pick(rows: list[dict], key: str, value: str, n: int, image: str) -> dict | None:
    for r in rows:
        if r.get(key) == value and r["n"] == n and r["image"] == image:
            return r
    return None


def _targets(b: _Bench, run: dict) -> list[dict]:
    n = 36 if 36 in b.ns else max(b.ns)
    img = "640x480"
    out = []

    def target(name, value, limit, better, what, n_=n, cpu=None):
        met = None if value is None or not math.isfinite(value) else (value < limit if better == "<" else value >= limit)
        out.append({"target": name, "what": what, "n": n_, "image": img, "value": value, "value_cpu": cpu,
                    "limit": f"{better} {limit:g}", "met": met})

    def per_view_cpu(row):
        return row["cpu_ms"] / row["n"] if row and row.get("cpu_ms") is not None else None

    p = _pick(b.stages, "stage", "perception (segment+scan+cones)", n, img)
    target("perception_per_view_ms", p["per_view_ms"] if p else None, TARGETS["perception_per_view_ms"], "<",
           "segment + scan + cones per view, whole image (the pipeline's path), ms", cpu=per_view_cpu(p))
    pb = _pick(b.stages, "stage", "perception, band only (baseline)", n, img)
    target("perception_band_per_view_ms", pb["per_view_ms"] if pb else None, TARGETS["perception_per_view_ms"],
           "<", "the same on the scan band only (softgrasp.baselines.band), ms", cpu=per_view_cpu(pb))
    p = _pick(b.stages, "stage", "plan (hull+edge filter+grasp score)", n, img)
    target("plan_ms", p["median_ms"] if p else None, TARGETS["plan_ms"], "<", "hull + edge filter + grasp score, ms",
           cpu=p.get("cpu_ms") if p else None)
    p = _pick(b.stages, "stage", "nbv: choose a view (inner bound + score every candidate)", n, img)
    target("nbv_choose_ms", p["median_ms"] if p else None, TARGETS["nbv_choose_ms"], "<",
           f"capture.policy=nbv: choosing the next view among {n} candidates, ms", cpu=p.get("cpu_ms") if p else None)
    v = _pick(b.baselines, "comparison", "hull: polygon vs 3-D voxel carving", n, img)
    target("voxel_ratio", v["ratio"] if v else None, TARGETS["voxel_ratio"], ">=",
           "3-D voxel carving time / polygon intersection time, same cell")
    total = run.get("cli", {}).get("total_ms", run["in_process"]["median_ms"])
    cpu = run["in_process"].get("cpu_ms")
    target("run_s", total / 1e3, TARGETS["run_s"], "<",
           "one run with the recording, after start-up (result.json timings_ms.total"
           + (" of a CLI run)" if "cli" in run else ", in-process)") + "; value_cpu: in-process CPU time",
           n_=run["n"], cpu=None if cpu is None else cpu / 1e3)
    # issue 17
    sw = (getattr(b, "sweeps", None) or {}).get("after")
    target("sweep_runs_per_s", sw["runs_per_s"] if sw else None, TARGETS["sweep_runs_per_s"], ">=",
           f"a sweep of n = 36, execute=dryrun, recording=off on {os.cpu_count()} cores (hydra/launcher=cores), runs/s "
           "of the whole command" + (f"; between its fixed costs (first job at {sw['first_job_s']:.1f} s, the summary "
                                    f"{sw['summary_s']:.1f} s) {sw['steady_runs_per_s']:.2f} runs/s"
                                    if sw and "steady_runs_per_s" in sw else ""))
    p = _pick(b.stages, "stage", "plan (hull+edge filter+grasp score)", n, img)
    target("plan_ms_17", p["median_ms"] if p else None, TARGETS["plan_ms_17"], "<",
           "hull + edge filter + grasp score, ms (issue 17's target)", cpu=p.get("cpu_ms") if p else None)
    target("perception_band_ms_17", pb["per_view_ms"] if pb else None, TARGETS["perception_band_ms_17"], "<",
           "segment + scan + cones per view on the band (issue 17's target), ms", cpu=per_view_cpu(pb))
    g = _pick(b.baselines, "comparison", "hull: polygon vs 2-D grid carving", n, img)
    target("grid_ratio", g["ratio"] if g else None, TARGETS["grid_ratio"], ">=",
           "2-D grid carving time / polygon intersection time, at the cell of IoU 0.99")
    target("run_s_17", total / 1e3, TARGETS["run_s_17"], "<", "the recorded run above (issue 17's target)",
           n_=run["n"], cpu=None if cpu is None else cpu / 1e3)
    cap = run.get("cli", run["in_process"]).get("timings_ms", {}).get("capture")
    if cap is not None and math.isfinite(total):
        target("run_without_render_s", (total - cap) / 1e3, TARGETS["run_s"], "<",
               "the same run less its capture stage (the simulator's rendering; a real rig's camera and arm "
               "take its place)", n_=run["n"])
    return out


# ---------------------------------------------------------------- output
def _max_number_diff(a, b) -> float:
    """The largest |difference| of the numbers two result.json dicts hold at the same place (timings,
    ids and the band key left out); inf where their keys or strings differ."""
    skip = {"timings_ms", "run_id", "band"}
    if isinstance(a, dict) and isinstance(b, dict):
        ka, kb = set(a) - skip, set(b) - skip
        return max((_max_number_diff(a[k], b[k]) for k in ka), default=0.0) if ka == kb else float("inf")
    if isinstance(a, list) and isinstance(b, list):
        return max((_max_number_diff(x, y) for x, y in zip(a, b)), default=0.0) if len(a) == len(b) else float("inf")
    if isinstance(a, bool) or isinstance(b, bool) or not isinstance(a, (int, float)) or not isinstance(b, (int, float)):
        return 0.0 if a == b else float("inf")
    return abs(float(a) - float(b))


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "nan"
        return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"
    return str(v)


def _table(rows: list[dict], cols: tuple[str, ...]) -> str:
    cells = [list(cols)] + [[_fmt(r.get(c)) for c in cols] for r in rows]
    w = [max(len(row[i]) for row in cells) for i in range(len(cols))]
    lines = ["  ".join(c.ljust(w[i]) if i == 0 else c.rjust(w[i]) for i, c in enumerate(row)) for row in cells]
    lines.insert(1, "  ".join("-" * x for x in w))
    return "\n".join(lines)


def format_tables(result: dict) -> str:
    parts = ["stages (median and IQR per run of n views, ms):", _table(result["stages"], STAGE_COLUMNS), "",
             "baselines (ratio = baseline_ms / ours_ms, same run):", _table(result["baselines"], BASELINE_COLUMNS),
             "", "targets:"]
    for t in result["targets"]:
        met = {True: "met", False: "MISSED", None: "n/a"}[t["met"]]
        cpu = "" if t.get("value_cpu") is None else f", CPU {_fmt(t['value_cpu'])}"
        parts.append(f"  {t['target']:<28} {_fmt(t['value']):>8} (target {t['limit']}, n={t['n']}{cpu}) {met}")
    return "\n".join(parts)


def plot_scaling(result: dict, path: Path) -> None:
    """Each stage's cost per run vs n (640×480) and vs image size (n = 36), log scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from softgrasp.io.atomic import write_bytes

    rows = result["stages"]
    names = list(dict.fromkeys(r["stage"] for r in rows if not r["stage"].startswith("render setup")
                               and not r["stage"].startswith("perception (") and not r["stage"].startswith("plan (")))
    ns = sorted({r["n"] for r in rows if r["stage"] == "hull"})
    sizes = sorted({r["image"] for r in rows if r["stage"] == "hull"}, key=lambda s: math.prod(map(int, s.split("x"))))
    n_ref = 36 if 36 in ns else ns[-1]
    from matplotlib.ticker import NullFormatter

    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2), sharey=True)
    colours = plt.get_cmap("tab20").colors
    for ax in axes:
        ax.set_prop_cycle(color=[colours[(2 * i) % 20 + (i // 10) % 2] for i in range(len(names))])
    for name in names:
        style = "--" if "baseline" in name else "-"
        pts = [(r["n"], r["median_ms"], r["q1_ms"], r["q3_ms"]) for n in ns for r in rows
               if r["stage"] == name and r["n"] == n and r["image"] == sizes[0]]
        if pts:
            x, y, lo, hi = map(np.asarray, zip(*pts))
            axes[0].errorbar(x, y, yerr=[y - lo, hi - y], fmt="o" + style, ms=4, capsize=2, label=name)
        pts = [(math.prod(map(int, s.split("x"))) / 1e6, r["median_ms"], r["q1_ms"], r["q3_ms"]) for s in sizes
               for r in rows if r["stage"] == name and r["n"] == n_ref and r["image"] == s]
        if pts:
            x, y, lo, hi = map(np.asarray, zip(*pts))
            axes[1].errorbar(x, y, yerr=[y - lo, hi - y], fmt="o" + style, ms=4, capsize=2, label=name)
    axes[0].set(xscale="log", yscale="log", xlabel="views n", ylabel="ms per run (median, IQR bars)",
                title=f"cost vs n ({sizes[0]})")
    axes[0].set_xticks(ns, [str(n) for n in ns])
    axes[1].set(xscale="log", xlabel="image size (megapixels)", title=f"cost vs image size (n = {n_ref})")
    axes[1].set_xticks([math.prod(map(int, s.split("x"))) / 1e6 for s in sizes], sizes)
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.xaxis.set_minor_formatter(NullFormatter())
    axes[1].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_bytes(path, buf.getvalue())


def run_bench(quick: bool = False, repeats: int | None = None, profile: bool = True, log=print,
              voxel_full: bool = False) -> dict:
    """Measure everything; the dict bench.json holds."""
    import numpy

    load0 = os.getloadavg()
    t_start = time.perf_counter()
    b = _Bench(quick, repeats, log=log)
    b.voxel_full = voxel_full
    for w, h in b.sizes:
        b.run_size(w, h)
    if not quick:
        b.mujoco_render()
    log("bench: slices (views at several heights)")
    b.slices_cost()
    log("bench: one run, recording=off: band path vs whole image")
    b.per_run_band()
    b.sweeps = {}
    if not quick:
        b.sweep_throughput()
    log("bench: whole runs")
    run = b.run_runs()
    targets = _targets(b, run)
    profiles = {}
    if profile and not quick:
        missed = {t["target"] for t in targets if t["met"] is False}
        log(f"bench: profiling the missed targets {sorted(missed)}")
        if "perception_per_view_ms" in missed:
            profiles["perception_per_view"] = b.profile_perception(36)
        if "plan_ms" in missed and (36, "640x480") in b.saved:
            profiles["plan"] = b.profile_plan(36)
        if "run_s" in missed:
            profiles["run"] = b.profile_run(36)
    return {
        "schema": "softgrasp-bench/1", "quick": quick,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                    "numpy": numpy.__version__, "loadavg_start": load0, "loadavg_end": os.getloadavg()},
        "setup": {"overrides": POSE, "iou_target": IOU_TARGET, "cell_ladder_mm": list(CELL_LADDER_MM),
                  "repeats": {"cheap stages": 3 * b.R, "grid carving": b.R, "passes, voxels, loop, mujoco, logging":
                              b.R_slow},
                  "cameras": "fx, fy x (width/640); cx, cy moved to the image centre"},
        "stages": b.stages, "baselines": b.baselines, "targets": targets, "run": run, "profiles": profiles,
        "run_band": b.run_band, "sweeps": b.sweeps,
        "voxel_full_volume": b.voxel_check,
        "bench_wall_s": time.perf_counter() - t_start,
    }


# printed by --help: plain text, as a terminal shows it (the module docstring is for the code)
_DESCRIPTION = """\
Time every stage of a run (render, segment, scan, cones, hull, edge filter, grasp score,
execute in MuJoCo, rerun logging) for n = 12, 36, 72 views and images of 640x480 and
1280x1024, with, in the same process, the baselines (softgrasp/baselines/):

  - perception on the whole image (the paper's way) vs. on the scan curve's band only;
  - the polygon intersection vs. 2-D occupancy-grid and 3-D voxel carving, each at the
    cell where the grid first reaches IoU 0.99 against the polygon hull;
  - the vectorised grasp score vs. a plain per-angle Python loop (checked equal).

Prints a table (median per run, interquartile range, median per view) and writes bench.json
atomically; docs/bench.md explains the numbers. --quick is a smoke test."""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m softgrasp bench", description=_DESCRIPTION,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smoke test: n=12, 640x480, 3 repeats")
    ap.add_argument("--out", default="bench.json", help="where to write the JSON (default bench.json)")
    ap.add_argument("--plot", default=None, help="also write the scaling plot (PNG) there")
    ap.add_argument("--repeats", type=int, default=None, help="repeats of the cheap stages / 3")
    ap.add_argument("--no-profile", action="store_true", help="skip the profiles of missed targets")
    ap.add_argument("--voxel-full", action="store_true",
                    help="also carve the whole voxel volume once (n=36, 640x480) to check the layer extrapolation")
    try:
        args = ap.parse_args(list(sys.argv[1:] if argv is None else argv))
    except SystemExit as e:  # argparse already printed its one line
        return int(e.code or 0)
    if args.repeats is not None and args.repeats < 1:
        print("softgrasp: error: --repeats must be >= 1", file=sys.stderr)
        return 2
    from softgrasp.io.atomic import write_json

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    result = run_bench(args.quick, args.repeats, profile=not args.no_profile, log=log, voxel_full=args.voxel_full)
    print(format_tables(result))
    write_json(args.out, result)
    print(f"softgrasp: wrote {args.out}")
    if args.plot:
        plot_scaling(result, Path(args.plot))
        print(f"softgrasp: wrote {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
