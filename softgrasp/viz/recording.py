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
    world/nbv/*              capture.policy=nbv, on the view timeline (the order taken): the hull,
                             the inner bound, the candidates' scores and the next pose per decision

The curves h(θ) and J(θ) twice: drawn as static 2-D plots (``plots2d/h``, ``plots2d/J``: x the
angle in degrees, the value scaled into a 360 × 180 box with its own tick labels), so that they show
whatever the timeline; and as scalars on the ``theta_cdeg`` timeline (angle in hundredths of a degree,
``curves/h`` in mm and ``curves/J``) for hovering.  ``summary`` is the outcome as text.

The blueprint opens on the answer: the ``view`` timeline, following to the last view; the image with
its mask and scan; the grasp plane seen from above, framed on the hull (the camera ring and the cones
are in the recording but hidden: tick them on in the panel's entity list); h(θ) and J(θ) with the
chosen angle; the MuJoCo execution (scrub ``sim_time`` to play it; at the last view it shows the
end state); and in a second tab the PNG plots and the log.  The framing needs the hull, which is known
only at the end, so the file starts with the same layout unframed (what an interrupted run keeps) and
:meth:`RunRecorder.close` sends the framed one, made active.
"""

from __future__ import annotations

from functools import singledispatch
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

__all__ = ["RunRecorder", "RERUN_VERSION", "log_result", "read_entity_paths", "read_blueprint", "log_report",
           "release_closed_recordings"]

RERUN_VERSION = rr.__version__
_RED, _GREY, _GREEN, _BLUE, _ORANGE = (230, 40, 40), (150, 150, 150), (40, 200, 80), (60, 120, 230), (255, 160, 0)
_MAGENTA, _CYAN, _WOOD = (220, 50, 220), (0, 200, 220), (150, 110, 60)
#: the grasp plane's colours, one per kind of geometry (the legend the panel's labels repeat)
LEGEND = {"truth": _GREEN, "exact-cone hull": _GREY, "hull": _RED, "real vertex": _ORANGE, "fake vertex": _CYAN,
          "grasp": _MAGENTA, "cameras": _BLUE}
_NBV_INNER, _NBV_CAND = (250, 230, 60), (120, 120, 255)  # capture.policy=nbv: the inner bound, the candidates
_SUMMARY_ORDER = ["execute", "grasp", "metrics", "edges", "checks"]  # the "result" panel: the outcome first
_PLOT_W, _PLOT_H = 360.0, 180.0  # the static 2-D plots' box (x: degrees)


def _blueprint(frame: tuple[float, float, float, float] | None = None, plots: list[str] | None = None,
               sim: bool = False, slices: bool = False) -> rrb.Blueprint:
    """The run's layout.  ``frame`` (x, y, z, half-extent, world mm): the grasp plane's panel looks
    straight down on that square (with a margin); None leaves the viewer's own framing.  ``plots``:
    the PNG plots' names for the second tab; ``sim``: a MuJoCo execution to show; ``slices``: views at
    several heights, whose stack gets a 3-D tab of its own (hidden in the plane's panel)."""
    hidden = rrb.EntityBehavior(visible=False)
    eye = None
    if frame is not None:
        x, y, z, half = frame
        # rerun's 3-D eye has a vertical field of view of ~60°: at 2.6 half-extents the square fills
        # ~80 % of the panel's height
        eye = rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=[x, y, z + 2.6 * half], look_target=[x, y, z],
                                eye_up=[0.0, 1.0, 0.0])
    plane = rrb.Spatial3DView(name="grasp plane, from above (world mm)", origin="/world",
                              contents=["+ /world/**", "- /world/sim/**"], eye_controls=eye,
                              overrides={"/world/cones": hidden, "/world/cameras": hidden,
                                         **({"/world/slices": hidden} if slices else {})},
                              line_grid=rrb.LineGrid3D(visible=False))
    right: rrb.Container | rrb.View = plane
    if sim:
        right = rrb.Vertical(plane, rrb.Spatial3DView(name="execution (MuJoCo; sim_time plays it)", origin="/world",
                                                      contents=["/world/sim/**", "/world/truth"]),
                             row_shares=[3, 2])
    run = rrb.Horizontal(
        rrb.Vertical(
            rrb.Spatial2DView(name="view: image, mask, scan", origin="/",
                              contents=["capture/**", "segment/**", "scan_circle/**"]),
            rrb.Horizontal(
                rrb.Spatial2DView(name="h(θ) [mm] vs θ [deg]", origin="/plots2d/h", visual_bounds=_plot_bounds()),
                rrb.Spatial2DView(name="J(θ) vs θ [deg]", origin="/plots2d/J", visual_bounds=_plot_bounds()),
            ),
            rrb.TextDocumentView(name="result", origin="/summary"),
            row_shares=[6, 3, 2],
        ),
        right,
        column_shares=[1, 1],
        name="run",
    )
    extra: list[rrb.Container | rrb.View] = []
    if slices:
        extra.append(rrb.Spatial3DView(name="slices: hulls at their heights, the stack between them (world mm)",
                                       origin="/world", contents=["/world/slices/**", "/world/grasp/**",
                                                                  "/world/cameras"]))
    if plots:
        extra.append(rrb.Grid(*[rrb.Spatial2DView(name=n, origin=f"/plots/{n}") for n in plots], name="plots"))
    extra.append(rrb.TextLogView(name="log", origin="/log"))
    extra.append(rrb.Horizontal(rrb.TimeSeriesView(name="h(θ) [mm] (theta_cdeg timeline)", origin="/curves/h"),
                                rrb.TimeSeriesView(name="J(θ) (theta_cdeg timeline)", origin="/curves/J"),
                                name="curves on θ"))
    return rrb.Blueprint(rrb.Tabs(run, *extra, active_tab=0),
                         rrb.TimePanel(timeline="view", play_state="following"),
                         collapse_panels=False)


def _plot_bounds() -> rrb.VisualBounds2D:
    return rrb.VisualBounds2D(x_range=[-70.0, _PLOT_W + 20.0], y_range=[-22.0, _PLOT_H + 42.0])


def _frame(points: list[np.ndarray], z: float, margin: float = 1.15) -> tuple[float, float, float, float] | None:
    """The square (centre x, y, z, half-extent) holding every point, with a margin; None without points."""
    pts = [np.asarray(p, float).reshape(-1, 2) for p in points if p is not None and len(p)]
    if not pts:
        return None
    p = np.vstack(pts)
    p = p[np.isfinite(p).all(axis=1)]
    if not len(p):
        return None
    lo, hi = p.min(axis=0), p.max(axis=0)
    c = (lo + hi) / 2
    half = max(float((hi - lo).max()) / 2 * margin, 5.0)
    return float(c[0]), float(c[1]), float(z), half


def _nice_ticks(lo: float, hi: float, n: int = 4) -> list[float]:
    """Round tick values covering [lo, hi] (about n of them)."""
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / n
    mag = 10 ** np.floor(np.log10(raw))
    step = min((m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw), default=10 * mag)
    first = np.ceil(lo / step) * step
    return [float(v) for v in np.arange(first, hi + 1e-9 * step, step)]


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
        self._framed: list[np.ndarray] = []  # grasp-plane points the final framing holds (world mm)
        self._z = 0.0
        self._plots: list[str] = []
        self._sim = False
        self._slices = False  # views at several heights (slices) were logged
        self._summary: dict[str, str] = {}  # the outcome, by topic, for the "result" panel
        self._view_time: dict[int, int] = {}  # capture.policy=nbv: a view's place in the order taken
        self._view_now: int | None = None  # the view timeline's current step (set_view)
        self._legend_extra: dict[str, tuple[int, int, int]] = {}  # legend entries of this run only
        if self.enabled:
            self.stream = rr.RecordingStream("softgrasp", recording_id=recording_id)
            _save(self.stream, self.path, _blueprint())  # unframed: what an interrupted run keeps
            self.stream.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            self.stream.log("segment/mask", rr.AnnotationContext(
                [(0, "background", (0, 0, 0, 0)), (1, "object", (255, 255, 0, 110))]), static=True)

    # ------------------------------------------------------------- primitives
    def _log(self, path: str, obj, static: bool = False) -> None:
        if self.stream is not None:
            self.stream.log(path, obj, static=static)

    def set_view(self, i: int) -> None:
        """The ``view`` timeline at view ``i`` (a run that chose its views: at its place in their order)."""
        self._set_view_seq(self._view_time.get(int(i), int(i)))

    def _set_view_seq(self, seq: int) -> None:
        if self.stream is not None:
            self.stream.set_time("view", sequence=int(seq))
            self._view_now = int(seq)  # what rows sent as columns carry on the view timeline (trace3d)

    def view_order(self, order: list[int]) -> None:
        """capture.policy=nbv: the views were taken in ``order`` (pose indices), and the ``view``
        timeline follows that order (step k is the k-th view taken), so scrubbing it replays the choice."""
        self._view_time = {int(i): k for k, i in enumerate(order)}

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
        taken = f" (taken #{self._view_time[i] + 1})" if i in self._view_time else ""
        self.text(f"view {i}{taken}: {status}", "INFO" if status == "used" else "WARN")

    def nbv_steps(self, z: float, steps: list[dict], candidates_xy: np.ndarray) -> None:
        """capture.policy=nbv, decision by decision on the ``view`` timeline (at the view that
        completed it): the hull (``world/nbv/hull``), the inner bound (``world/nbv/inner``), every
        candidate pose not yet taken sized and labelled by its score (``world/nbv/candidates``), the
        pose chosen next (``world/nbv/next``) and the bound in the log.  ``steps``: dicts with ``views``
        (taken so far), ``hull``, ``inner`` ((k, 2) mm), ``J_bound``, ``why`` and, where the candidates were
        scored after it, ``candidates`` (k, 2), ``candidate_ids`` (k,) pose indices, ``scores`` (k,) and,
        where one was taken, ``pick`` (a pose index)."""
        if self.stream is None:
            return
        self._legend_extra.update({"inner bound": _NBV_INNER, "nbv candidates": _NBV_CAND})

        def ring(p):
            p = np.asarray(p, float).reshape(-1, 2)
            return [np.column_stack([np.vstack([p, p[:1]]), np.full(len(p) + 1, z)])] if len(p) >= 3 else []

        for s in steps:
            self._set_view_seq(max(int(s["views"]) - 1, 0))
            self._log("world/nbv/hull", rr.LineStrips3D(ring(s["hull"]), colors=[LEGEND["hull"]], radii=0.3))
            self._log("world/nbv/inner", rr.LineStrips3D(ring(s["inner"]), colors=[_NBV_INNER], radii=0.3))
            if "candidates" in s:
                sc = np.asarray(s["scores"], float)
                top = max(float(sc.max()), 1e-9) if len(sc) else 1.0
                xyz = np.column_stack([np.asarray(s["candidates"], float), np.full(len(sc), z)])
                self._log("world/nbv/candidates", rr.Points3D(xyz, colors=[_NBV_CAND], radii=0.8 + 3.2 * sc / top,
                                                              labels=[f"{v:.2f}" for v in sc]))
                if "pick" in s:
                    p = np.asarray(candidates_xy, float)[int(s["pick"])]
                    self._log("world/nbv/next", rr.Points3D([[*p, z]], colors=[_MAGENTA], radii=4.5,
                                                            labels=[f"next: pose {int(s['pick'])}"]))
                else:  # stalled: the candidates scored, none worth taking
                    self._log("world/nbv/next", rr.Clear(recursive=False))
            else:  # the last decision: nothing chosen after it
                self._log("world/nbv/candidates", rr.Clear(recursive=False))
                self._log("world/nbv/next", rr.Clear(recursive=False))
            jb = s.get("J_bound")
            nxt = ""
            if "pick" in s:  # the candidates lie on the camera circle, outside the framed square: their best here
                sc, idx = np.asarray(s["scores"], float), np.asarray(s["candidate_ids"], int)
                ranked = ", ".join(f"pose {idx[b]} {sc[b]:.2f}" for b in np.argsort(-sc, kind="stable")[:3])
                nxt = f"; next: pose {int(s['pick'])} (best scores: {ranked})"
            self.text(f"nbv after {int(s['views'])} views: J bound "
                      f"{'unbounded' if jb is None else f'{jb:.4f}'}, {s['why']}{nxt}")

    def cone(self, i: int, apex: np.ndarray, dir_s: np.ndarray, dir_e: np.ndarray, z: float, reach: float) -> None:
        if self.stream is None:
            return
        self.set_view(i)
        a = np.array([*apex, z])
        pts = [[a, a + reach * np.array([*dir_s, 0.0])], [a, a + reach * np.array([*dir_e, 0.0])]]
        self._log(f"world/cones/{i}", rr.LineStrips3D(pts, colors=[(120, 120, 255, 90)], radii=0.2))

    def plane(self, z: float, cameras: np.ndarray, hull_vertices: np.ndarray | None = None,
              is_real: np.ndarray | None = None, truth: np.ndarray | None = None,
              exact_hull: np.ndarray | None = None, real_points: np.ndarray | None = None) -> None:
        """The grasp-plane geometry, static (it is the run's outcome, not a view's).

        ``is_real`` (m,) flags the hull's vertices that belong to a real corner; ``real_points``
        (r, 2) one vertex per corner (several hull vertices a fraction of a mm apart can make one
        corner): the corners are drawn once each, at ``real_points`` (``is_real``'s own where not given).
        """
        if self.stream is None:
            return

        def ring(p):
            p = np.asarray(p, float)
            return [np.column_stack([np.vstack([p, p[:1]]), np.full(len(p) + 1, z)])]

        self._z = float(z)
        if len(cameras):
            cameras = np.asarray(cameras, float)
            if cameras.shape[1] == 2:  # (k, 2): on the plane
                cameras = np.column_stack([cameras, np.full(len(cameras), z)])
            self._log("world/cameras", rr.Points3D(cameras,
                                                   colors=[LEGEND["cameras"]], radii=2.0,
                                                   labels=[str(i) for i in range(len(cameras))]), static=True)
        if truth is not None:
            self._framed.append(np.asarray(truth, float))
            self._log("world/truth", rr.LineStrips3D(ring(truth), colors=[LEGEND["truth"]], radii=0.4),
                      static=True)
        if exact_hull is not None:
            self._framed.append(np.asarray(exact_hull, float))
            self._log("world/exact_hull", rr.LineStrips3D(ring(exact_hull), colors=[LEGEND["exact-cone hull"]],
                                                          radii=0.25), static=True)
        if hull_vertices is not None:
            self._framed.append(np.asarray(hull_vertices, float))
            self._log("world/hull", rr.LineStrips3D(ring(hull_vertices), colors=[LEGEND["hull"]], radii=0.3),
                      static=True)
            real = np.zeros(len(hull_vertices), bool) if is_real is None else np.asarray(is_real, bool)
            hv = np.asarray(hull_vertices, float)
            corners = hv[real] if real_points is None else np.asarray(real_points, float).reshape(-1, 2)
            self._log("world/vertices/real", rr.Points3D(np.column_stack([corners, np.full(len(corners), z)]),
                                                         colors=[LEGEND["real vertex"]], radii=1.6), static=True)
            self._log("world/vertices/fake", rr.Points3D(np.column_stack([hv[~real], np.full(int((~real).sum()), z)]),
                                                         colors=[LEGEND["fake vertex"]], radii=0.9), static=True)
            self.summary("edges", f"**{len(corners)} real corner{'s' if len(corners) != 1 else ''}**, "
                                  f"{int((~real).sum())} fake vertices of the hull's {len(hv)}")

    def slices(self, hulls: list[tuple[float, np.ndarray]], truths: list[tuple[float, np.ndarray]]) -> None:
        """Views at several heights: each slice's hull (and true section) at its height,
        ``world/slices/z<z>/hull|truth``, and the stack as a mesh between the hulls
        (``world/slices/stack``; the true one, densely sliced, ``world/slices/true_stack``), static.
        How the stack is interpolated: :func:`softgrasp.stages.slices.loft`."""
        from softgrasp.stages.slices import loft

        if self.stream is None:
            return
        self._slices = True

        def ring(p, z):
            p = np.asarray(p, float)
            return [np.column_stack([np.vstack([p, p[:1]]), np.full(len(p) + 1, z)])]

        for z, v in hulls:
            self._log(f"world/slices/z{z:g}/hull", rr.LineStrips3D(ring(v, z), colors=[LEGEND["hull"]], radii=0.3),
                      static=True)
        for name, polys, rgba in (("stack", hulls, (230, 60, 60, 90)), ("true_stack", truths, (60, 200, 90, 60))):
            if len(polys) >= 2:
                verts, tris = loft(polys)
                self._log(f"world/slices/{name}", rr.Mesh3D(vertex_positions=verts, triangle_indices=tris,
                                                            albedo_factor=rgba), static=True)

    def true_mesh(self, mesh: tuple[np.ndarray, np.ndarray] | None) -> None:
        """The object's true shape where it is known (a simulated solid, a dataset's truth.mesh): its
        convex pieces as one mesh, ``world/slices/true_mesh``, static, translucent."""
        if self.stream is None or mesh is None:
            return
        verts, tris = mesh
        self._log("world/slices/true_mesh", rr.Mesh3D(vertex_positions=np.asarray(verts, np.float32),
                                                      triangle_indices=np.asarray(tris, np.uint32),
                                                      albedo_factor=(60, 200, 90, 50)), static=True)

    def grasp(self, z: float, contacts: np.ndarray, centroid: np.ndarray, tips: np.ndarray | None,
              tip_radius: float | None, label: str) -> None:
        if self.stream is None:
            return
        c3 = np.column_stack([contacts, np.full(2, z)])
        self._framed.append(np.asarray(contacts, float))
        self._log("world/grasp/contacts", rr.Points3D(c3, colors=[LEGEND["grasp"]], radii=1.5, labels=[label, ""]),
                  static=True)
        self._log("world/grasp/line", rr.LineStrips3D([c3], colors=[LEGEND["grasp"]], radii=0.4), static=True)
        self._log("world/centroid", rr.Points3D([[*centroid, z]], colors=[(255, 255, 255)], radii=1.0), static=True)
        if tips is not None:
            self.fingertips(z, tips, float(tip_radius))

    def fingertips(self, z: float, tips: np.ndarray, tip_radius: float) -> None:
        """Where the planned fingertip centres close to, in the grasp plane."""
        tips = np.asarray(tips, float)
        self._framed.append(np.vstack([tips[:, :2] + tip_radius, tips[:, :2] - tip_radius]))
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
        self.plot2d("plots2d/h", theta_deg, h_mm, None, "θ [deg]", "h [mm]", _RED)
        self.plot2d("plots2d/J", phi_deg, J, chosen_deg, "θ [deg]", "J", _BLUE)

    def plot2d(self, path: str, x: np.ndarray, y: np.ndarray, mark_x: float | None, x_label: str, y_label: str,
               color: tuple[int, int, int]) -> None:
        """A static line plot at ``path`` (a 2-D space): the curve scaled into the 360 × 180 box,
        with its frame, tick labels and, at ``mark_x``, a marked vertical line.  Static, so it shows
        whatever the timeline (a time series only shows on its own timeline)."""
        if self.stream is None:
            return
        x, y = np.asarray(x, float), np.asarray(y, float)
        ok = np.isfinite(x) & np.isfinite(y)
        if ok.sum() < 2:
            return
        x, y = x[ok], y[ok]
        order = np.argsort(x, kind="stable")
        x, y = x[order], y[order]
        x0, x1 = float(x.min()), float(x.max())
        y0, y1 = float(y.min()), float(y.max())
        if y1 - y0 < 1e-12 * max(1.0, abs(y1)):
            y0, y1 = y0 - 1.0, y1 + 1.0
        pad = 0.05 * (y1 - y0)
        y0, y1 = y0 - pad, y1 + pad
        sx = _PLOT_W / max(x1 - x0, 1e-12)

        def to(px, py):  # data -> box; image y grows downwards, so the value is flipped
            return np.column_stack([(np.asarray(px) - x0) * sx, _PLOT_H - (np.asarray(py) - y0) / (y1 - y0) * _PLOT_H])

        self._log(f"{path}/curve", rr.LineStrips2D([to(x, y)], colors=[color], radii=0.8), static=True)
        box = np.array([[0, 0], [_PLOT_W, 0], [_PLOT_W, _PLOT_H], [0, _PLOT_H], [0, 0]], float)
        self._log(f"{path}/frame", rr.LineStrips2D([box], colors=[_GREY], radii=0.4), static=True)
        xt, yt = _nice_ticks(x0, x1), _nice_ticks(y0, y1)
        pts = np.vstack([to(xt, [y0] * len(xt)) + [0.0, 8.0], to([x0] * len(yt), yt) - [24.0, 0.0]])
        labels = [f"{v:g}" for v in xt] + [f"{v:.3g}" for v in yt]
        pts = np.vstack([pts, [[_PLOT_W / 2, _PLOT_H + 26.0], [-30.0, -12.0]]])
        labels += [x_label, y_label]
        self._log(f"{path}/ticks", rr.Points2D(pts, radii=0.01, colors=[(200, 200, 200)], labels=labels,
                                               show_labels=True), static=True)
        if mark_x is not None and np.isfinite(mark_x):
            m = to([mark_x, mark_x], [y0, y1])
            self._log(f"{path}/chosen", rr.LineStrips2D([m], colors=[_MAGENTA], radii=0.6,
                                                        labels=[f"chosen θ = {mark_x:.2f}°"], show_labels=True),
                      static=True)

    def image(self, path: str, png_bytes: bytes) -> None:
        if path.startswith("plots/"):
            self._plots.append(path.split("/", 1)[1])
        self._log(path, rr.EncodedImage(contents=png_bytes, media_type="image/png"), static=True)

    def summary(self, topic: str, line: str) -> None:
        """One line of the outcome (the "result" panel), by topic: a later line on a topic replaces it."""
        self._summary[topic] = line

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
        self._sim = True
        if object_section_mm is not None and object_height_mm is not None:
            p = np.asarray(object_section_mm, float)
            lo = np.column_stack([np.vstack([p, p[:1]]), np.zeros(len(p) + 1)])
            hi = lo + [0.0, 0.0, float(object_height_mm)]
            strips = [lo, hi] + [np.stack([a, b]) for a, b in zip(lo[:-1], hi[:-1])]
            self._log("world/sim/object/prism", rr.LineStrips3D(strips, colors=[_WOOD], radii=0.5), static=True)
        # one column per entity (rr.send_columns) instead of a log call per frame: the same rows at the
        # same sim_time, ~0.15 s less a recorded MuJoCo run (a trace is ~180 frames × 4 entities)
        if not frames:
            return
        t = np.array([float(f["t"]) for f in frames], float)
        phase = None
        for f in frames:  # the phase's changes: a few lines
            if f.get("phase") is not None and f["phase"] != phase:
                phase = f["phase"]
                self.stream.set_time("sim_time", duration=float(f["t"]))
                self._log("world/sim/phase", rr.TextLog(f"sim phase: {phase}"))
        rigid = [i for i, f in enumerate(frames) if "object_pos_mm" in f and f.get("object_quat_wxyz") is not None]
        if rigid:
            wxyz = np.array([frames[i]["object_quat_wxyz"] for i in rigid], float).reshape(-1, 4)
            self._columns("world/sim/object", t[rigid], rr.Transform3D.columns(
                translation=np.array([frames[i]["object_pos_mm"] for i in rigid], float).reshape(-1, 3),
                quaternion=wxyz[:, [1, 2, 3, 0]]))
        moved = [i for i, f in enumerate(frames) if "object_pos_mm" in f and f.get("object_quat_wxyz") is None]
        if moved:
            self._points("world/sim/object", t[moved], [[frames[i]["object_pos_mm"]] for i in moved], _WOOD, 2.0)
        held = [i for i, f in enumerate(frames) if "tips_mm" in f]
        if held:
            tips = [np.asarray(frames[i]["tips_mm"], float).reshape(-1, 3) for i in held]
            if tip_radius_mm is not None:
                k = [len(p) for p in tips]
                self._columns("world/sim/fingertips", t[held],
                              rr.Ellipsoids3D.columns(centers=np.concatenate(tips),
                                                      half_sizes=np.full((sum(k), 3), float(tip_radius_mm))).partition(k),
                              rr.Ellipsoids3D.columns(colors=[(60, 120, 230, 160)] * len(held), fill_mode=["solid"] * len(held)))
            else:
                self._points("world/sim/fingertips", t[held], tips, (200, 200, 200), 3.0)
        # contacts at every frame (none: an empty batch, where a Clear was logged), forces where they are known
        self._points("world/sim/contacts", t, [f.get("contacts_mm") or [] for f in frames], _GREEN, 1.0)
        pushed = [i for i, f in enumerate(frames) if not f.get("contacts_mm") or f.get("forces_n") is not None]
        if pushed:
            orig = [np.asarray(frames[i].get("contacts_mm") or np.zeros((0, 3)), float).reshape(-1, 3) for i in pushed]
            vec = [np.asarray(frames[i]["forces_n"], float).reshape(-1, 3) * float(force_scale_mm_per_n)
                   if frames[i].get("contacts_mm") else np.zeros((0, 3)) for i in pushed]
            k = [len(o) for o in orig]
            self._columns("world/sim/forces", t[pushed],
                          rr.Arrows3D.columns(origins=np.concatenate(orig), vectors=np.concatenate(vec)).partition(k),
                          rr.Arrows3D.columns(colors=[_ORANGE] * len(pushed), radii=[0.4] * len(pushed)))
        self.stream.set_time("sim_time", duration=float(t[-1]))  # what is logged after the trace: at its end

    def _columns(self, path: str, t_s: np.ndarray, *columns) -> None:
        """Rows of ``path`` on the ``sim_time`` timeline at ``t_s`` (s), one per time: each of ``columns``
        (a ``.columns()`` list) holds a batch a row.  Each row also stands at the ``view`` timeline's
        current step, as a logged row would: on that timeline the last row wins, so at the last view the
        execution panel shows the end state."""
        t_s = np.asarray(t_s, float)
        index = [rr.TimeColumn("sim_time", duration=t_s)]
        if self._view_now is not None:
            index.append(rr.TimeColumn("view", sequence=np.full(len(t_s), self._view_now, np.int64)))
        self.stream.send_columns(path, indexes=index, columns=[c for cols in columns for c in cols])

    def _points(self, path: str, t_s: np.ndarray, rows: list, color: tuple, radius: float) -> None:
        """A Points3D row at each time of ``t_s``: ``rows`` [(k, 3) mm], one colour and radius each."""
        pts = [np.asarray(p, float).reshape(-1, 3) for p in rows]
        self._columns(path, t_s, rr.Points3D.columns(positions=np.concatenate(pts) if pts else np.zeros((0, 3))
                                                     ).partition([len(p) for p in pts]),
                      rr.Points3D.columns(colors=[color] * len(pts), radii=[radius] * len(pts)))

    def _legend(self, frame: tuple[float, float, float, float]) -> None:
        """The grasp plane's legend: a column of coloured dots with their names (``world/legend``),
        beside the framed square (the panel is wider than it is tall, so that strip is in view)."""
        x, y, z, half = frame
        colours = {n: c for n, c in LEGEND.items() if n != "cameras"} | self._legend_extra
        names = list(colours)
        step = 2 * half / 12
        pts = [[x + 1.05 * half, y + half - (k + 0.5) * step, z] for k in range(len(names))]
        self._log("world/legend", rr.Points3D(pts, colors=[colours[n] for n in names], radii=0.12 * step,
                                              labels=names, show_labels=True), static=True)

    def flush_soon(self) -> None:
        """Start writing what is logged so far to the file, without waiting: rerun's own threads write the
        views' images (tens of MB) while the run draws its plots, and :meth:`close` has less to wait for."""
        if self.stream is not None:
            self.stream.flush(timeout_sec=0.0)

    def close(self) -> None:
        """The outcome text and the framed layout (made active), then the file is finished."""
        if self.stream is not None:
            try:
                frame = _frame(self._framed, self._z)
                if frame is not None:
                    self._legend(frame)
                if self._summary:
                    order = sorted(self._summary, key=lambda t: _SUMMARY_ORDER.index(t) if t in _SUMMARY_ORDER else 99)
                    self._log("summary", rr.TextDocument("\n\n".join(self._summary[t] for t in order),
                                                         media_type=rr.MediaType.MARKDOWN), static=True)
                _send_blueprint(self.stream, _blueprint(frame, self._plots, self._sim, self._slices))
            finally:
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
    from softgrasp.stages.checks import ViewConsistency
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
            z = float((v.planned or v.pose).z_mm)  # the view's own height (several heights: its slice's)
            rec.cone(v.index, v.cone.apex, v.cone.dir_s, v.cone.dir_e, z, reach)

    @log_result.register(Silhouettes)
    def _(s: Silhouettes, rec: RunRecorder, ctx) -> None:
        cams = np.array([v.pose.as_tuple()[:3] for v in s.used]).reshape(-1, 3)  # each at its own height
        rec.plane(float(ctx.z_mm), cams)

    @log_result.register(ViewConsistency)
    def _(c: ViewConsistency, rec: RunRecorder, ctx) -> None:
        for d in c.report.get("dropped_views", []):
            rec.text(f"view {d['view']} left out by the checks: {d['why']}", "WARN")
        if c.report.get("dropped_views"):
            rec.summary("checks", "views left out (alone, they disagreed with all the others): "
                                  + ", ".join(str(d["view"]) for d in c.report["dropped_views"]))

    @log_result.register(Edges)
    def _(e: Edges, rec: RunRecorder, ctx) -> None:
        rec.plane(float(ctx.z_mm), np.zeros((0, 2)), np.asarray(e.hull.vertices), np.asarray(e.is_real),
                  real_points=np.asarray(e.real_points))

    @log_result.register(Grasp)
    def _(g: Grasp, rec: RunRecorder, ctx) -> None:
        c = g.choice
        rec.grasp(g.z_mm, c.contacts, c.centroid, None, None, f"θ={c.theta_deg:.1f}° J={c.J:.4f}")
        rec.curves(np.rad2deg(g.h_theta_rad), g.h_mm, c.curve_phi_deg, c.curve_J, c.theta_deg)
        rec.summary("grasp", f"**grasp θ = {c.theta_deg:.2f}°**, J = {c.J:.4f}, d = {c.d_mm:.1f} mm, "
                             f"α = {c.alpha_deg:.1f}° ({'–'.join(c.contact_kinds)} contacts)")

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
            rec.summary("execute", f"**execution ({x.backend}): {'held' if ok else 'FAILED'}** — {x.outcome.get('reason')}")
        else:
            rec.summary("execute", f"execution: not simulated ({x.backend})")

    @log_result.register(Metrics)
    def _(m: Metrics, rec: RunRecorder, ctx) -> None:
        rec.plane(float(ctx.z_mm), np.zeros((0, 2)), truth=m.truth_mm, exact_hull=m.exact_hull_mm)
        v = m.values
        parts = [f"IoU {v['iou']:.3f} vs truth" if "iou" in v else None,
                 f"{v['iou_vs_exact']:.3f} vs the exact-cone hull" if "iou_vs_exact" in v else None,
                 f"J-regret {v['J_regret']:.4f}" if "J_regret" in v else None,
                 f"grasp angle error {v['grasp_theta_error_deg']:.2f}°" if "grasp_theta_error_deg" in v else None]
        if any(parts):
            rec.summary("metrics", "against the truth: " + ", ".join(p for p in parts if p))


FORCE_ARROW_MM_PER_N = 2.0  # contact-force arrows in run.rrd: 15 N → 30 mm
_register_stage_types()


def _blueprint_storage(stream: rr.RecordingStream, blueprint: rrb.Blueprint, use):
    """Build ``blueprint`` in a stream of its own and hand its contents to ``use`` (storage -> None).

    rerun's public calls (``RecordingStream.save(default_blueprint=...)``, ``send_blueprint``) build
    the blueprint in a hidden stream that nothing ever disconnects: in rerun-sdk 0.41 each call
    leaves two threads and its buffers behind (a sweep worker running 100 jobs held 200 threads).
    So the blueprint stream is built here, exactly as ``rerun.blueprint.api.create_in_memory_blueprint``
    does, and disconnected once ``use`` has taken its contents.  Those are internal rerun calls
    (rerun-sdk is pinned); returns False where they are missing (another release).
    """
    try:
        import rerun_bindings as bindings
        from rerun.recording_stream import RecordingStream

        bp_stream = RecordingStream._from_native(bindings.new_blueprint(
            application_id=stream.get_application_id(), make_default=False, make_thread_default=False,
            default_enabled=True))
    except (ImportError, AttributeError, TypeError):  # pragma: no cover - another rerun release
        return False
    try:
        bp_stream.set_time("blueprint", sequence=0)
        blueprint.to_blueprint()._log_to_stream(bp_stream)
        use(bp_stream.memory_recording().storage)
    finally:
        bp_stream.flush()
        bp_stream.disconnect()
    return True


def _save(stream: rr.RecordingStream, path: Path, blueprint: rrb.Blueprint) -> None:
    """Start ``stream``'s file sink at ``path`` with ``blueprint`` as the default layout."""
    import rerun_bindings as bindings

    if not _blueprint_storage(stream, blueprint, lambda storage: bindings.save(
            path=str(path), default_blueprint=storage, recording=stream.to_native(), write_footer=True)):
        stream.save(str(path), default_blueprint=blueprint)  # pragma: no cover - another rerun release


def _send_blueprint(stream: rr.RecordingStream, blueprint: rrb.Blueprint) -> None:
    """Send ``blueprint`` into ``stream``'s sinks as the active and default layout."""
    import rerun_bindings as bindings

    if not _blueprint_storage(stream, blueprint, lambda storage: bindings.send_blueprint(
            storage, True, True, recording=stream.to_native())):
        stream.send_blueprint(blueprint, make_active=True, make_default=True)  # pragma: no cover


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


def read_blueprint(path: Path) -> dict[str, dict[str, Any]]:
    """The layout an .rrd opens with (its last blueprint), read back with rerun's own reader:
    ``{blueprint entity path: {component column: value}}`` (the last row's value; e.g.
    ``"/time_panel": {"TimePanelBlueprint:timeline": ["view"], ...}``).  {} if it holds none."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    latest: tuple[Any, dict[str, dict[str, Any]]] | None = None
    for bp in reader.blueprints():  # the reader's order is not the order they were sent in: log_time is
        out: dict[str, dict[str, Any]] = {}
        sent = None
        for chunk in reader.store(store=bp).stream():
            cols = chunk.to_record_batch().to_pydict()
            row = out.setdefault(str(chunk.entity_path), {})
            for name, values in cols.items():
                if ":" in name and values:
                    row[name] = values[-1]
            times = [t for t in cols.get("log_time", []) if t is not None]
            sent = max([sent, *times]) if sent is not None else max(times, default=None)
        if latest is None or (sent is not None and (latest[0] is None or sent > latest[0])):
            latest = (sent, out)
    return {} if latest is None else latest[1]


def log_report(path: Path, pngs: dict[str, bytes], table_text: str, recording_id: str, root: str = "report",
               application_id: str = "softgrasp_report", markdown: bool = False) -> None:
    """A set of figures and a text as one recording at ``path`` (``report.rrd``, ``reproduce.rrd``).

    Its own RecordingStream with an explicit ``recording_id``, the file sink started before
    anything is logged; entities ``<root>/summary`` (text) and ``<root>/plots/<name>`` (PNG), all
    static, and nothing else (no run entities).  The layout: the summary beside a grid of the
    figures, each panel named after its figure.
    """
    names = list(pngs)
    stream = rr.RecordingStream(application_id, recording_id=recording_id)
    views: list[rrb.View] = [rrb.TextDocumentView(name="summary", origin=f"/{root}/summary")]
    views += [rrb.Spatial2DView(name=n, origin=f"/{root}/plots/{n}") for n in names]
    _save(stream, path, rrb.Blueprint(rrb.Horizontal(views[0], rrb.Grid(*views[1:]), column_shares=[1, 3])
                                      if len(views) > 1 else views[0], collapse_panels=True))
    try:
        stream.log(f"{root}/summary", rr.TextDocument(
            table_text, media_type=rr.MediaType.MARKDOWN if markdown else rr.MediaType.TEXT), static=True)
        for n in names:
            stream.log(f"{root}/plots/{n}", rr.EncodedImage(contents=pngs[n], media_type="image/png"), static=True)
    finally:
        stream.flush()
        stream.disconnect()
        del stream
        release_closed_recordings()
