"""The one module that talks to rerun: streams, entity paths, blueprint.

rerun's Python API moves between releases; keeping every call here is one place
to follow it.  Pinned: rerun-sdk 0.41.0 (a recording opens in a matching viewer).

Entity paths mirror the pipeline.  Per-view stages log on the ``view`` timeline
(scrub it to walk through the views):

    capture/image            the view as the camera took it (BGR)
    segment/mask             the binary mask after noise elimination
    scan_circle/curve        the grasp plane's image curve
    scan_circle/arcs         the candidate object arcs on it
    scan_circle/theta_s|e    where the walk enters / leaves the object

The grasp plane is a 3-D space in world millimetres, z up (true coordinates):

    world/cameras            camera centres, world/cones/<i> silhouette wedges
    world/hull               the visual hull, world/vertices/real|fake
    world/truth              the true cross-section, world/exact_hull the exact-cone hull
    world/grasp/*            chosen contacts, closing line, fingertips

and the curves on the ``theta_cdeg`` timeline (angle in hundredths of a degree):
``curves/h`` (h(θ), mm) and ``curves/J``.
"""

from __future__ import annotations

from functools import singledispatch
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

__all__ = ["RunRecorder", "RERUN_VERSION", "log_result", "read_entity_paths", "log_report",
           "release_closed_recordings"]

RERUN_VERSION = rr.__version__
_RED, _GREY, _GREEN, _BLUE, _ORANGE = (230, 40, 40), (150, 150, 150), (40, 200, 80), (60, 120, 230), (255, 160, 0)


def _blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(name="view: image, mask, scan", origin="/",
                                  contents=["capture/**", "segment/**", "scan_circle/**"]),
                rrb.Horizontal(
                    rrb.TimeSeriesView(name="h(θ) [mm]", origin="/curves/h"),
                    rrb.TimeSeriesView(name="J(θ)", origin="/curves/J"),
                ),
                row_shares=[3, 2],
            ),
            rrb.Spatial3DView(name="grasp plane (world mm)", origin="/world"),
            column_shares=[1, 1],
        ),
        collapse_panels=False,
    )


class RunRecorder:
    """One RecordingStream per run, with an explicit recording id and its file sink started first.

    Sweep workers are reused processes: the implicit global recording would leak
    from one job into the next, so nothing here touches it.
    """

    def __init__(self, path: Path | None, recording_id: str, enabled: bool = True, images: bool = True):
        self.enabled = enabled and path is not None
        self.last_curve: np.ndarray | None = None  # the scan curve, kept for views that were not scanned
        self.images = images
        self.path = Path(path) if path is not None else None
        self.stream = None
        if self.enabled:
            self.stream = rr.RecordingStream("softgrasp", recording_id=recording_id)
            _save(self.stream, self.path, _blueprint())
            self.stream.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            self.stream.log("segment/mask", rr.AnnotationContext(
                [(0, "background", (0, 0, 0, 0)), (1, "object", (255, 255, 0, 110))]), static=True)

    # ------------------------------------------------------------- primitives
    def _log(self, path: str, obj, static: bool = False) -> None:
        if self.stream is not None:
            self.stream.log(path, obj, static=static)

    def set_view(self, i: int) -> None:
        if self.stream is not None:
            self.stream.set_time("view", sequence=int(i))

    def text(self, msg: str, level: str = "INFO") -> None:
        self._log("log", rr.TextLog(msg, level=level))

    # ---------------------------------------------------------------- stages
    def view(self, i: int, image: np.ndarray | None, mask: np.ndarray | None, curve: np.ndarray | None,
             scan=None, status: str = "used") -> None:
        """Everything of one view, at view=i."""
        if self.stream is None:
            return
        self.set_view(i)
        if image is not None and self.images:
            self._log("capture/image", rr.Image(image, color_model="BGR"))
        if mask is not None and self.images:
            self._log("segment/mask", rr.SegmentationImage(mask))
        if curve is not None:
            self._log("scan_circle/curve", rr.LineStrips2D([np.vstack([curve, curve[:1]])], colors=[_GREY],
                                                           radii=0.5), static=True)
        if scan is not None:
            th = scan.profile_theta
            arcs = []
            for a, b in scan.arcs_deg:
                k = np.flatnonzero(((np.rad2deg(th) - a) % 360) <= ((b - a) % 360))
                arcs.append(curve[k] if curve is not None and len(k) else np.zeros((0, 2)))
            self._log("scan_circle/arcs", rr.LineStrips2D(arcs, colors=[_ORANGE], radii=1.0))
            self._log("scan_circle/theta_s", rr.Points2D([scan.p_s], colors=[_GREEN], radii=2.5,
                                                         labels=[f"θs {np.rad2deg(scan.theta_s):.2f}°"]))
            self._log("scan_circle/theta_e", rr.Points2D([scan.p_e], colors=[_BLUE], radii=2.5,
                                                         labels=[f"θe {np.rad2deg(scan.theta_e):.2f}°"]))
        else:
            self._log("scan_circle/arcs", rr.Clear(recursive=False))
        self.text(f"view {i}: {status}", "INFO" if status == "used" else "WARN")

    def cone(self, i: int, apex: np.ndarray, dir_s: np.ndarray, dir_e: np.ndarray, z: float, reach: float) -> None:
        if self.stream is None:
            return
        self.set_view(i)
        a = np.array([*apex, z])
        pts = [[a, a + reach * np.array([*dir_s, 0.0])], [a, a + reach * np.array([*dir_e, 0.0])]]
        self._log(f"world/cones/{i}", rr.LineStrips3D(pts, colors=[(120, 120, 255, 90)], radii=0.2))

    def plane(self, z: float, cameras: np.ndarray, hull_vertices: np.ndarray | None = None,
              is_real: np.ndarray | None = None, truth: np.ndarray | None = None,
              exact_hull: np.ndarray | None = None) -> None:
        """The grasp-plane geometry, static (it is the run's outcome, not a view's)."""
        if self.stream is None:
            return

        def ring(p):
            p = np.asarray(p, float)
            return [np.column_stack([np.vstack([p, p[:1]]), np.full(len(p) + 1, z)])]

        if len(cameras):
            self._log("world/cameras", rr.Points3D(np.column_stack([cameras, np.full(len(cameras), z)]),
                                                   colors=[_BLUE], radii=2.0,
                                                   labels=[str(i) for i in range(len(cameras))]), static=True)
        if truth is not None:
            self._log("world/truth", rr.LineStrips3D(ring(truth), colors=[_GREEN], radii=0.4), static=True)
        if exact_hull is not None:
            self._log("world/exact_hull", rr.LineStrips3D(ring(exact_hull), colors=[_GREY], radii=0.25), static=True)
        if hull_vertices is not None:
            self._log("world/hull", rr.LineStrips3D(ring(hull_vertices), colors=[_RED], radii=0.3), static=True)
            real = np.zeros(len(hull_vertices), bool) if is_real is None else np.asarray(is_real, bool)
            v3 = np.column_stack([hull_vertices, np.full(len(hull_vertices), z)])
            self._log("world/vertices/real", rr.Points3D(v3[real], colors=[_ORANGE], radii=1.2), static=True)
            self._log("world/vertices/fake", rr.Points3D(v3[~real], colors=[_GREY], radii=0.5), static=True)

    def grasp(self, z: float, contacts: np.ndarray, centroid: np.ndarray, tips: np.ndarray | None,
              tip_radius: float | None, label: str) -> None:
        if self.stream is None:
            return
        c3 = np.column_stack([contacts, np.full(2, z)])
        self._log("world/grasp/contacts", rr.Points3D(c3, colors=[_GREEN], radii=1.5, labels=[label, ""]), static=True)
        self._log("world/grasp/line", rr.LineStrips3D([c3], colors=[_GREEN], radii=0.4), static=True)
        self._log("world/centroid", rr.Points3D([[*centroid, z]], colors=[(255, 255, 255)], radii=1.0), static=True)
        if tips is not None:
            self.fingertips(z, tips, float(tip_radius))

    def fingertips(self, z: float, tips: np.ndarray, tip_radius: float) -> None:
        """Where the planned fingertip centres close to, in the grasp plane."""
        self._log("world/grasp/fingertips", rr.Ellipsoids3D(
            centers=np.column_stack([tips, np.full(len(tips), z)]), half_sizes=[[tip_radius] * 3] * len(tips),
            colors=[(200, 200, 200, 120)]), static=True)

    def curves(self, theta_deg: np.ndarray, h_mm: np.ndarray, phi_deg: np.ndarray, J: np.ndarray,
               chosen_deg: float) -> None:
        if self.stream is None:
            return
        self._log("curves/h", rr.SeriesLines(colors=[_RED], names=["h(θ) mm"]), static=True)
        self._log("curves/J", rr.SeriesLines(colors=[_BLUE], names=["J(θ)"]), static=True)
        for path, x, y in (("curves/h", theta_deg, h_mm), ("curves/J", phi_deg, J)):
            seq = np.round(np.asarray(x) * 100).astype(np.int64)
            seq, keep = np.unique(seq, return_index=True)
            self.stream.send_columns(path, indexes=[rr.TimeColumn("theta_cdeg", sequence=seq)],
                                     columns=rr.Scalars.columns(scalars=np.asarray(y, float)[keep]))
        self._log("curves/J_chosen", rr.TextLog(f"chosen grasp θ = {chosen_deg:.3f}°"), static=True)

    def image(self, path: str, png_bytes: bytes) -> None:
        self._log(path, rr.EncodedImage(contents=png_bytes, media_type="image/png"), static=True)

    def trace3d(self, frames: list[dict], object_section_mm: np.ndarray | None = None,
                object_height_mm: float | None = None, tip_radius_mm: float | None = None,
                force_scale_mm_per_n: float = 2.0) -> None:
        """A simulation trace on the ``sim_time`` timeline (object, fingertips, contacts), mm.

        Each frame is a dict: ``t`` (s), ``object_pos_mm`` (3,), ``tips_mm`` (2, 3),
        ``contacts_mm`` (list of (3,)); optionally ``object_quat_wxyz`` (4,) (the object
        then moves as a rigid frame carrying the prism outline ``object_section_mm``,
        given in the object's frame, extruded to ``object_height_mm``), ``forces_n``
        (list of (3,), one per contact, drawn as arrows at ``force_scale_mm_per_n``) and
        ``phase`` (logged as text when it changes).

            world/sim/object          object pose (Transform3D) or its origin (point)
            world/sim/object/prism    the prism's edges, in the object frame
            world/sim/fingertips      the fingertip spheres
            world/sim/contacts        contact points
            world/sim/forces          contact forces (on the object), arrows
        """
        if self.stream is None:
            return
        if object_section_mm is not None and object_height_mm is not None:
            p = np.asarray(object_section_mm, float)
            lo = np.column_stack([np.vstack([p, p[:1]]), np.zeros(len(p) + 1)])
            hi = lo + [0.0, 0.0, float(object_height_mm)]
            strips = [lo, hi] + [np.stack([a, b]) for a, b in zip(lo[:-1], hi[:-1])]
            self._log("world/sim/object/prism", rr.LineStrips3D(strips, colors=[_RED], radii=0.5), static=True)
        phase = None
        for f in frames:
            self.stream.set_time("sim_time", duration=float(f["t"]))
            if f.get("phase") is not None and f["phase"] != phase:
                phase = f["phase"]
                self._log("world/sim/phase", rr.TextLog(f"sim phase: {phase}"))
            if "object_pos_mm" in f:
                if f.get("object_quat_wxyz") is not None:
                    w, x, y, z = (float(v) for v in f["object_quat_wxyz"])
                    self._log("world/sim/object", rr.Transform3D(
                        translation=np.asarray(f["object_pos_mm"], float),
                        quaternion=rr.Quaternion(xyzw=[x, y, z, w])))
                else:
                    self._log("world/sim/object", rr.Points3D([f["object_pos_mm"]], colors=[_RED], radii=2.0))
            if "tips_mm" in f:
                tips = np.asarray(f["tips_mm"], float)
                if tip_radius_mm is not None:
                    self._log("world/sim/fingertips", rr.Ellipsoids3D(
                        centers=tips, half_sizes=[[float(tip_radius_mm)] * 3] * len(tips),
                        colors=[(60, 120, 230, 160)], fill_mode="solid"))
                else:
                    self._log("world/sim/fingertips", rr.Points3D(tips, colors=[(200, 200, 200)], radii=3.0))
            if f.get("contacts_mm"):
                self._log("world/sim/contacts", rr.Points3D(f["contacts_mm"], colors=[_GREEN], radii=1.0))
                if f.get("forces_n") is not None:
                    vec = np.asarray(f["forces_n"], float).reshape(-1, 3) * float(force_scale_mm_per_n)
                    self._log("world/sim/forces", rr.Arrows3D(origins=f["contacts_mm"], vectors=vec,
                                                              colors=[_ORANGE], radii=0.4))
            else:  # nothing touching: do not leave the last contacts on screen
                self._log("world/sim/contacts", rr.Clear(recursive=False))
                self._log("world/sim/forces", rr.Clear(recursive=False))

    def close(self) -> None:
        if self.stream is not None:
            self.stream.flush()
            self.stream.disconnect()
            self.stream = None
            release_closed_recordings()


# ------------------------------------------------------- stage results, by type
@singledispatch
def log_result(x: Any, rec: RunRecorder, ctx) -> None:
    """Log a stage's typed result at its entity paths; a type not known here logs nothing."""


def _register_stage_types() -> None:
    """The loggers of softgrasp's own result types (imported here: stages never import viz)."""
    from softgrasp.stages.base import View
    from softgrasp.stages.cones import Silhouettes
    from softgrasp.stages.edge_filter import Edges
    from softgrasp.stages.evaluate import Metrics
    from softgrasp.stages.execute import Execution
    from softgrasp.stages.grasp_score import Grasp
    from softgrasp.stages.scan.circle import scan_curve_samples

    @log_result.register(View)
    def _(v: View, rec: RunRecorder, ctx) -> None:
        if v.scan is not None:
            rec.last_curve = scan_curve_samples(v.camera, len(v.scan.profile_theta))[1]
        mask = None if v.segmentation is None else v.segmentation.mask
        status = "used" if v.status == "used" else f"skipped: {v.error}"
        rec.view(v.index, v.image, mask, rec.last_curve, v.scan if v.status == "used" else None,
                 status=status)
        if v.status == "used" and v.cone is not None:
            reach = 1.2 * float(ctx.capture.path.radius_mm) if ctx.capture is not None else 240.0
            rec.cone(v.index, v.cone.apex, v.cone.dir_s, v.cone.dir_e, float(ctx.z_mm), reach)

    @log_result.register(Silhouettes)
    def _(s: Silhouettes, rec: RunRecorder, ctx) -> None:
        cams = np.array([v.pose.as_tuple()[:2] for v in s.used]).reshape(-1, 2)
        rec.plane(float(ctx.z_mm), cams)

    @log_result.register(Edges)
    def _(e: Edges, rec: RunRecorder, ctx) -> None:
        rec.plane(float(ctx.z_mm), np.zeros((0, 2)), np.asarray(e.hull.vertices), np.asarray(e.is_real))

    @log_result.register(Grasp)
    def _(g: Grasp, rec: RunRecorder, ctx) -> None:
        c = g.choice
        rec.grasp(g.z_mm, c.contacts, c.centroid, None, None, f"θ={c.theta_deg:.1f}° J={c.J:.4f}")
        rec.curves(np.rad2deg(g.h_theta_rad), g.h_mm, c.curve_phi_deg, c.curve_J, c.theta_deg)

    @log_result.register(Execution)
    def _(x: Execution, rec: RunRecorder, ctx) -> None:
        rec.fingertips(float(ctx.z_mm), x.plan.tip_targets_mm, float(x.tip_radius_mm))
        if x.trace is not None:
            rec.trace3d(x.trace, object_section_mm=x.trace_object_mm, object_height_mm=x.trace_height_mm,
                        tip_radius_mm=x.tip_radius_mm, force_scale_mm_per_n=FORCE_ARROW_MM_PER_N)
        if x.outcome.get("simulated"):
            ok = x.outcome.get("success")
            rec.text(f"execute ({x.backend}, μ_f={x.outcome.get('friction', float('nan')):g}): "
                     f"{'success' if ok else 'failure'}: {x.outcome.get('reason')}", "INFO" if ok else "WARN")

    @log_result.register(Metrics)
    def _(m: Metrics, rec: RunRecorder, ctx) -> None:
        rec.plane(float(ctx.z_mm), np.zeros((0, 2)), truth=m.truth_mm, exact_hull=m.exact_hull_mm)


FORCE_ARROW_MM_PER_N = 2.0  # contact-force arrows in run.rrd: 15 N → 30 mm
_register_stage_types()


def _save(stream: rr.RecordingStream, path: Path, blueprint: rrb.Blueprint) -> None:
    """Start ``stream``'s file sink at ``path`` with ``blueprint`` as the default layout.

    ``RecordingStream.save(default_blueprint=...)`` builds the blueprint in a
    hidden stream of its own that nothing ever disconnects: in rerun-sdk 0.41 each
    call leaves two threads and its buffers behind (a sweep worker running 100 jobs
    held 200 threads).  So the blueprint stream is built here, exactly as
    ``rerun.blueprint.api.create_in_memory_blueprint`` does, and disconnected once
    the file sink holds its contents.  Those are internal rerun calls (rerun-sdk is
    pinned); if they change, the public call is used.
    """
    try:
        import rerun_bindings as bindings
        from rerun.recording_stream import RecordingStream

        bp_stream = RecordingStream._from_native(bindings.new_blueprint(
            application_id=stream.get_application_id(), make_default=False, make_thread_default=False,
            default_enabled=True))
    except (ImportError, AttributeError, TypeError):  # pragma: no cover - another rerun release
        stream.save(str(path), default_blueprint=blueprint)
        return
    try:
        bp_stream.set_time("blueprint", sequence=0)
        blueprint.to_blueprint()._log_to_stream(bp_stream)
        memory = bp_stream.memory_recording()
        bindings.save(path=str(path), default_blueprint=memory.storage, recording=stream.to_native(),
                      write_footer=True)
    finally:
        bp_stream.flush()
        bp_stream.disconnect()


def release_closed_recordings() -> None:
    """Free the native side of every RecordingStream no longer referenced.

    rerun keeps a disconnected stream's buffers and threads until an orphan sweep
    runs (with the blueprint stream of :func:`_save`, a reused sweep worker grew by
    ~2.3 MB and 2 threads a run, and joblib replaced it with a "memory leak" warning).  rerun-sdk 0.41 exposes the
    sweep as ``rerun_bindings.flush_and_cleanup_orphaned_recordings``; where a
    release lacks it, nothing is done.
    """
    try:
        import rerun_bindings
    except ImportError:  # pragma: no cover - part of rerun-sdk
        return
    sweep = getattr(rerun_bindings, "flush_and_cleanup_orphaned_recordings", None)
    if sweep is not None:
        sweep()


def read_entity_paths(path: Path) -> tuple[list[str], list[str]]:
    """(entity paths, recording ids) of an .rrd file, read back with rerun's own reader."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    ids = [r.recording_id for r in reader.recordings()]
    return list(reader.store().schema().entity_paths()), ids


def log_report(path: Path, pngs: dict[str, bytes], table_text: str, recording_id: str) -> None:
    """A sweep report's plots and summary text as one recording at ``path`` (``report.rrd``).

    Its own RecordingStream with an explicit ``recording_id``, the file sink started
    before anything is logged; entities ``report/summary`` (text) and
    ``report/plots/<name>`` (PNG), all static.
    """
    names = list(pngs)
    stream = rr.RecordingStream("softgrasp_report", recording_id=recording_id)
    views = [rrb.TextDocumentView(name="summary", origin="/report/summary")]
    views += [rrb.Spatial2DView(name=n, origin=f"/report/plots/{n}") for n in names]
    _save(stream, path, rrb.Blueprint(rrb.Grid(*views), collapse_panels=True))
    try:
        stream.log("report/summary", rr.TextDocument(table_text, media_type=rr.MediaType.TEXT), static=True)
        for n in names:
            stream.log(f"report/plots/{n}", rr.EncodedImage(contents=pngs[n], media_type="image/png"), static=True)
    finally:
        stream.flush()
        stream.disconnect()
        del stream
        release_closed_recordings()
