"""One run: config in, every stage in order, result.json and run.rrd out.

capture → segment → scan_circle → cones → hull → edge_filter → grasp_score → execute.
The maths lives in the stages; this module only composes them, times them, logs
to the recorder and writes the result.  Whatever happens, result.json says how
the run ended (ok / failed / interrupted) and run.rrd keeps what was logged.
"""

from __future__ import annotations

import contextlib
import logging
import time
import uuid
from collections import defaultdict
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np
from hydra.utils import instantiate
from shapely.geometry import Polygon
from omegaconf import OmegaConf

from softgrasp.viz import plots
from softgrasp.camera.model import CameraModel
from softgrasp.config import validate
from softgrasp.errors import ConfigError, SoftgraspError, StageError
from softgrasp.objects import build_object
from softgrasp.viz.recording import RERUN_VERSION, RunRecorder
from softgrasp.io.atomic import write_json
from softgrasp.stages.evaluate import edge_metrics, exact_cone_hull, exact_cones, grasp_metrics, shape_metrics
from softgrasp.stages.capture import capture_views
from softgrasp.stages.cones import cone_from_pixels
from softgrasp.stages.edge_filter import filter_edges
from softgrasp.stages.execute.plan import plan_grasp
from softgrasp.stages.grasp_score import polar_radius, score_grasp
from softgrasp.stages.hull import visual_hull
from softgrasp.stages.scan.circle import scan_curve_samples, scan_view
from softgrasp.stages.segment.redness import segment

__all__ = ["run_pipeline", "build_camera", "build_rig"]

log = logging.getLogger("softgrasp")


def _version() -> str:
    try:
        return version("softgrasp")
    except PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        return "0+unknown"


class _Timer:
    def __init__(self):
        self.ms: dict[str, float] = defaultdict(float)

    @contextlib.contextmanager
    def __call__(self, stage: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.ms[stage] += 1e3 * (time.perf_counter() - t0)


def build_camera(cfg) -> CameraModel:
    """The camera model from ``camera`` (numbers) or ``camera.file`` (a calibration YAML)."""
    c = cfg.camera
    if c.get("file"):
        from softgrasp.camera.calibration import read_camera_file

        return read_camera_file(c.file)
    try:
        cam = CameraModel(width=int(c.image_size[0]), height=int(c.image_size[1]), fx=float(c.fx), fy=float(c.fy),
                          cx=float(c.cx), cy=float(c.cy), skew=float(c.skew), dist=tuple(float(x) for x in c.D),
                          xi=float(c.xi), tilt_rpy_deg=tuple(float(x) for x in c.tilt_rpy_deg),
                          max_elevation_deg=float(c.max_elevation_deg),
                          min_depression_deg=float(c.min_depression_deg))
        cam.validate()
    except (TypeError, ValueError) as e:
        key = str(e).split(":")[0] if str(e).startswith("camera") else "camera"
        raise ConfigError(key, str(e).split(":", 1)[-1].strip()) from None
    return cam


def build_rig(cfg, camera: CameraModel, obj):
    """Instantiate the capture backend named by ``capture._target_``."""
    factory = instantiate({"_target_": cfg.capture._target_, "_partial_": True})
    return factory(capture_cfg=cfg.capture, camera=camera, obj=obj, noise=cfg.noise, seed=int(cfg.seed))


def _needs_object(cfg) -> bool:
    return bool(cfg.perception.oracle) or cfg.capture.name == "sim"


def run_pipeline(cfg, run_dir: Path, progress: bool = True) -> dict:
    """Run every stage for ``cfg`` (a composed Config) and write run_dir/{result.json, run.rrd, plots/}.

    Returns the result dict (what result.json holds).  A SoftgraspError or an
    interruption is recorded in result.json and then re-raised.
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    timer = _Timer()
    t_start = time.perf_counter()
    result: dict = {
        "softgrasp_version": _version(), "rerun_sdk_version": RERUN_VERSION, "status": "running",
        "error": None, "run_id": uuid.uuid4().hex, "object": None, "n": None, "k1": None, "k2": None,
        "seed": None, "views": [], "hull": None, "edges": None, "grasp": None, "execute": None,
        "metrics": {}, "timings_ms": timer.ms, "notes": [],
    }
    rec = None
    try:
        validate(cfg)
        result.update(object=str(cfg.object.name), n=int(cfg.n), k1=float(cfg.k1), k2=float(cfg.k2),
                      seed=int(cfg.seed))
        rec = RunRecorder(run_dir / "run.rrd", result["run_id"], enabled=bool(cfg.recording.enabled),
                          images=bool(cfg.recording.images))
        with timer("setup"):
            camera = build_camera(cfg)
            obj = build_object(cfg.object) if _needs_object(cfg) else None
        _run_stages(cfg, camera, obj, rec, timer, result, run_dir, progress)
        result["status"] = "ok"
    except KeyboardInterrupt:
        result["status"] = "interrupted"
        result["error"] = {"type": "KeyboardInterrupt", "message": "interrupted by the user"}
        raise
    except SoftgraspError as e:
        result["status"] = "failed"
        result["error"] = {"type": type(e).__name__, "message": str(e)}
        raise
    except Exception as e:  # a bug: still leave a valid record, then let the traceback out
        result["status"] = "failed"
        result["error"] = {"type": type(e).__name__, "message": str(e)}
        raise
    finally:
        result["timings_ms"]["total"] = 1e3 * (time.perf_counter() - t_start)
        if rec is not None:
            with timer("recording"):
                rec.close()
        write_json(run_dir / "result.json", result)
    return result


def _run_stages(cfg, camera: CameraModel, obj, rec: RunRecorder, timer: _Timer, result: dict,
                run_dir: Path, progress: bool) -> None:
    z = float(cfg.capture.grasp_plane_z_mm)
    true_poses = None
    used_poses = []
    backend = str(cfg.execute.backend)
    if cfg.perception.oracle:
        result["notes"].append("perception=oracle: the hull is the exact cross-section, its true corners real")
        vertices, is_real = obj.polygon, obj.corners
        real_points = obj.corner_points()
        evidence = []
        centroid = obj.centroid
        face_normals = None
    else:
        with timer("capture"):
            rig = build_rig(cfg, camera, obj)
            if backend == "mujoco" and rig.truth is None:
                # Known before the first view: a real rig (or a dataset recorded without truth)
                # gives the shape to find, not one MuJoCo could be handed.
                backend = "dryrun"
                result["notes"].append("execute=mujoco needs the object's true shape, which this capture does not "
                                       "know: the grasp is planned and checked only, as with execute=dryrun")
            with rig:
                try:
                    caps = capture_views(rig, int(cfg.n), int(cfg.capture.retries), progress=progress)
                except BaseException as e:
                    result["views"] += [_view_entry(c) for c in getattr(e, "partial_captures", [])]
                    raise
                truth = rig.truth
                if hasattr(rig, "true_pose"):
                    true_poses = np.array([rig.true_pose(c.view, c.planned).as_tuple()[:2] for c in caps])
        obj = truth if truth is not None else obj
        if len(caps) != int(cfg.n):
            result["notes"].append(f"n={int(cfg.n)} asked, {len(caps)} views available from the capture backend")
            result["n"] = len(caps)
        if truth is not None:
            result["object"] = truth.name  # a replayed dataset names its own object
        else:  # a real rig: object= only sets what a simulation would render
            result["object"] = "unknown"
        z = float(rig.grasp_plane_z_mm)  # a recorded rig knows the height it was recorded at
        cam = rig.camera_model
        _, curve, _ = scan_curve_samples(cam, int(cfg.perception.scan.samples))
        cones = []
        for c in caps:
            entry = _view_entry(c)
            if hasattr(rig, "dataset_view_id") and rig.dataset_view_id(c.view) != c.view:
                # a replayed subset: which recorded view this is (a full replay's result.json
                # stays exactly the recording run's)
                entry["dataset_view"] = int(rig.dataset_view_id(c.view))
            result["views"].append(entry)
            if c.frame is None:
                rec.view(c.view, None, None, curve, None, status=f"skipped: {c.error}")
                continue
            seg = None
            try:
                with timer("segment"):
                    seg = segment(c.frame.image, cfg.perception.segment)
                with timer("scan_circle"):
                    sc = scan_view(seg.mask, seg.score, cam, cfg.perception.scan, view=c.view,
                                   image_bgr=c.frame.image)
                with timer("cones"):
                    cone = cone_from_pixels(cam, c.frame.pose.as_tuple(), sc.p_s, sc.p_e, c.view)
            except StageError as e:
                entry.update(status="skipped", error=str(e))
                rec.view(c.view, c.frame.image, None if seg is None else seg.mask, curve, None,
                         status=f"skipped: {e}")
                continue
            entry.update(theta_s_deg=float(np.rad2deg(sc.theta_s)), theta_e_deg=float(np.rad2deg(sc.theta_e)),
                         status="used", scan_method=sc.method, arcs=len(sc.arcs_deg))
            cones.append(cone)
            used_poses.append(c.frame.pose.as_tuple()[:2])
            with timer("recording"):
                rec.view(c.view, c.frame.image, seg.mask, curve, sc)
                rec.cone(c.view, cone.apex, cone.dir_s, cone.dir_e, z, 1.2 * float(cfg.capture.path.radius_mm))
        if len(cones) < 3:
            bad = [f"view {v['view']}: {v['error']}" for v in result["views"] if v["status"] != "used"]
            why = (f"unusable: {'; '.join(bad)}" if bad else
                   f"the capture gave only {len(caps)} view(s)"
                   + (f" (capture.dataset={cfg.capture.dataset} has {len(caps)})"
                      if cfg.capture.get("dataset") else ""))
            raise StageError("hull", f"only {len(cones)} usable views, need at least 3; {why}")
        with timer("hull"):
            hull = visual_hull(cones)
        with timer("edge_filter"):
            ef = filter_edges(hull.vertices, hull.lines, cfg.perception.edges)
        vertices, is_real, real_points, evidence, centroid = (hull.vertices, ef.is_real, ef.real_points,
                                                             ef.evidence, hull.centroid)
        face_normals = ef.face_normals
    if obj is not None and not obj.is_convex:
        result["notes"].append("the object is not convex: its concavities are invisible from outside, "
                               "so the hull is only an outer bound of the cross-section")
    hull_poly = Polygon(vertices)
    result["hull"] = {"vertices_mm": vertices, "centroid_mm": centroid, "area_mm2": hull_poly.area,
                      "n_vertices": len(vertices)}
    result["edges"] = {"real_vertices_mm": real_points, "is_real": is_real,
                       "evidence": [e.to_dict() for e in evidence], "n_real": len(real_points)}
    top = obj.height_mm if obj is not None else z * 2

    def feasible(contacts: np.ndarray, normals_in: np.ndarray) -> bool:
        plan = plan_grasp(contacts, normals_in, hull_poly, z, top, cfg.execute)
        # the hand's max_aperture_mm is between the tip surfaces, as MujocoHandConfig counts it
        gap = plan.aperture_mm - 2.0 * float(cfg.execute.tip_radius_mm)
        return plan.approach_clear and gap <= float(cfg.execute.max_aperture_mm)

    with timer("grasp_score"):
        g = score_grasp(vertices, is_real, float(cfg.k1), float(cfg.k2), cfg.grasp, centroid=centroid,
                        face_normals=face_normals, feasible=feasible)
        th = np.linspace(0, 2 * np.pi, 720, endpoint=False)
        h = polar_radius(np.asarray(vertices, float), g.centroid, th)
    if g.rejected:
        result["notes"].append(f"{g.rejected} better-scoring grasp lines were rejected: the hand could not "
                               "open wide enough or the open fingers would hit the hull")
    result["grasp"] = g.to_dict()
    with timer("execute"):
        plan = plan_grasp(g.contacts, g.normals_in, hull_poly, z, top, cfg.execute)
        result["execute"] = {"backend": backend, "plan": plan.to_dict(),
                             **_execute(cfg, backend, plan, g, np.asarray(vertices, float), obj, z, rec)}
        if backend != str(cfg.execute.backend):
            result["execute"]["requested_backend"] = str(cfg.execute.backend)
    if obj is not None:
        with timer("metrics"):
            m = shape_metrics(hull_poly, obj.shape)
            m.update(grasp_metrics(g, obj, float(cfg.k1), float(cfg.k2), cfg.grasp, float(cfg.metrics.corner_tol_mm)))
            m.update(edge_metrics(real_points, obj, float(cfg.metrics.corner_tol_mm)))
            exact = None
            if true_poses is not None:
                used = [v["view"] for v in result["views"] if v["status"] == "used"]
                exact = exact_cone_hull(obj, true_poses[used])
                for k, v in shape_metrics(hull_poly, exact.polygon).items():
                    m[f"{k}_vs_exact"] = v
                m["exact_iou"] = shape_metrics(exact.polygon, obj.shape)["iou"]
                m.update(_bearing_errors(cones, exact_cones(obj, true_poses[used]), result["views"]))
            result["metrics"] = m
    with timer("recording"):
        cams = np.array(used_poses).reshape(-1, 2)
        rec.plane(z, cams, np.asarray(vertices), np.asarray(is_real),
                  truth=None if obj is None else obj.polygon,
                  exact_hull=None if obj is None or true_poses is None else exact.vertices)
        rec.grasp(z, g.contacts, g.centroid, plan.tip_targets_mm, float(cfg.execute.tip_radius_mm),
                  f"θ={g.theta_deg:.1f}° J={g.J:.4f}")
        rec.curves(np.rad2deg(th), h, g.curve_phi_deg, g.curve_J, g.theta_deg)
    if not cfg.recording.plots:
        return
    with timer("plots"):
        pngs = plots.run_plots(run_dir / "plots", np.rad2deg(th), h, g, np.asarray(vertices), np.asarray(is_real),
                               None if obj is None else obj.polygon, cams)
        for name, data in pngs.items():
            rec.image(f"plots/{name}", data)


def _bearing_errors(cones: list, exact: list, views: list[dict]) -> dict:
    """Per-view error (deg) of each silhouette edge's world bearing against the exact cone's.

    This is the scan + cones stages' accuracy (with pose noise included, as the cones are
    built from the reported poses): where the hull misses its target, these numbers say
    whether the silhouettes are to blame.  Positive = the cone is wider on that side.
    """
    errs = []
    by_view = {v["view"]: v for v in views}
    for c, x in zip(cones, exact):
        def ang(u, w):
            return float(np.rad2deg(np.arctan2(u[0] * w[1] - u[1] * w[0], u @ w)))
        es, ee = ang(x.dir_s, c.dir_s), -ang(x.dir_e, c.dir_e)
        by_view[c.view].update(bearing_error_s_deg=es, bearing_error_e_deg=ee)
        errs += [es, ee]
    e = np.asarray(errs)
    if not len(e):
        return {}
    return {"bearing_error_mean_deg": float(e.mean()), "bearing_error_std_deg": float(e.std()),
            "bearing_error_max_deg": float(np.abs(e).max())}


def _view_entry(c) -> dict:
    """A ViewCapture's row of result.json ``views`` (the scan angles filled in once known)."""
    return {"view": c.view, **(c.frame.pose if c.frame else c.planned).to_dict(),
            "theta_s_deg": None, "theta_e_deg": None, "status": c.status, "error": c.error}


def _execute(cfg, backend: str, plan, g, hull_vertices: np.ndarray, obj, z: float, rec: RunRecorder) -> dict:
    if backend == "dryrun":
        return {"simulated": False, "success": bool(plan.approach_clear),
                "reason": "dry run: the plan is feasible" if plan.approach_clear
                else "dry run: the open fingers would hit the hull on the way down"}
    if obj is None:
        raise ConfigError("execute.backend", "mujoco needs the object's true shape (a simulated or recorded-with-truth run)")
    from softgrasp.stages.execute.mujoco import run_mujoco

    return run_mujoco(cfg, g, hull_vertices, obj, z, rec)


def config_to_yaml(cfg) -> str:
    return OmegaConf.to_yaml(cfg, resolve=True)
