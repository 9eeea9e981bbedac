"""One run: config in, the configured stages in order, result.json and run.rrd out.

The stages and their order come from ``pipeline.stages`` (conf/pipeline/*.yaml): each entry
names a config node with a ``_target_`` (or is such a node).  This module only composes them:
it builds them, runs the view stages once per view and the others once, times each, and hands
every typed result to the result (result.json) and to the recorder (run.rrd), which file it by
its type.  Whatever happens, result.json says how the run ended and run.rrd keeps what was logged.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata as _metadata
import sys
from pathlib import Path

from typing import TYPE_CHECKING

import numpy as np

from softgrasp.camera.model import build_camera
from softgrasp.config import command_line_overrides, moved_key_notes, validate
from softgrasp.errors import ConfigError, SoftgraspError, StageError
from softgrasp.results import RunResult
from softgrasp.stages.base import RunContext, View, run_together, settle_view
from softgrasp.stages.build import build_pipeline
from softgrasp.stages import band
from softgrasp.stages.capture import Capture, ViewCapture, Views, capture_one
from softgrasp.stages import slices as slicing
from softgrasp.stages.cones import Silhouettes
from softgrasp.sweeps import signals

# rerun and matplotlib are imported only by a run that records or plots (softgrasp.viz): a sweep
# worker with recording=off starts without them (~1.5 s of imports each)
RERUN_VERSION = _metadata.version("rerun-sdk")


class _NoRecorder:
    """What a run without a recording (recording.enabled=false) logs to: nothing."""

    enabled = False

    def __getattr__(self, name: str):
        return lambda *args, **kwargs: None


def _recorder(cfg, run_dir: Path, run_id: str):
    if not bool(cfg.recording.enabled):
        return _NoRecorder()
    from softgrasp.viz.recording import RunRecorder

    return RunRecorder(run_dir / "run.rrd", run_id, enabled=True, images=bool(cfg.recording.images))


def log_result(y, rec, ctx) -> None:
    """A result into the recording (softgrasp.viz.recording.log_result), when there is one."""
    if getattr(rec, "enabled", False):
        from softgrasp.viz.recording import log_result as _log_result

        _log_result(y, rec, ctx)

if TYPE_CHECKING:
    from softgrasp.viz.recording import RunRecorder

__all__ = ["run_pipeline", "build_camera"]


def run_pipeline(cfg, run_dir: Path, progress: bool = True) -> dict:
    """Run the stages of ``cfg`` (a composed config); write run_dir/{result.json, run.rrd, plots/}.

    Returns what result.json holds.  A SoftgraspError or an interruption (Ctrl-C, or SIGTERM where
    :mod:`softgrasp.sweeps.signals` handles it) is recorded in result.json (``status`` failed /
    interrupted) and then re-raised; so is a bug.
    ``progress`` shows a bar over the views only when stderr is a terminal: captured or
    redirected, a bar is kilobytes of ``\\r`` frames and no information.
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    res, rec, ctx, cap = RunResult(RERUN_VERSION), None, None, None
    with signals.in_run():  # SIGINT / SIGTERM raise only among the stages: never while result.json is written
        try:
            with signals.catching():
                validate(cfg)
                ctx = RunContext(camera=None, z_mm=float(cfg.capture.grasp_plane_z_mm), seed=int(cfg.seed),
                                 capture=cfg.capture, progress=bool(progress) and _is_terminal(sys.stderr))
                ctx.notes.extend(moved_key_notes(cfg, command_line_overrides()))
                res.identify(cfg, ctx)
                rec = _recorder(cfg, run_dir, res.run_id)
                with res.timed("setup"):
                    ctx.camera = build_camera(cfg)
                    stages = build_pipeline(cfg, ctx)
                    cap = _band_path(cfg, stages)
                if str(cfg.capture.get("policy", "uniform")) == "nbv" and not any(isinstance(st, Capture) for st in stages):
                    raise ConfigError("capture.policy", "nbv chooses the views a capture stage takes, and "
                                                        "pipeline.stages has none (pipeline=oracle?): use policy=uniform")
                x, i = None, 0
                while i < len(stages):
                    step = stages[i]
                    if isinstance(step, Capture) and step.policy == "nbv":  # capture and view stages, view by view
                        block = stages[i + 1] if i + 1 < len(stages) and isinstance(stages[i + 1], list) else []
                        i += 2 if block else 1
                        x = _nbv(step, block, stages[i:], ctx, res, rec)
                        if slicing.needs_slices(x, ctx):  # a single height of a non-prism: its one slice
                            x = _sliced(stages[i:], x, ctx, res, rec)
                            break
                        continue
                    if not isinstance(step, list):
                        x = _once(step, x, ctx, res, rec)
                        i += 1
                        continue
                    x = _per_view(step, x, ctx, res, rec)
                    if slicing.needs_slices(x, ctx):  # views at several heights: the rest once per slice
                        x = _sliced(stages[i + 1:], x, ctx, res, rec)
                        break
                    i += 1
                if cfg.recording.plots:
                    rec.flush_soon()  # the recording is written out while matplotlib draws
                    with res.timed("plots"):
                        from softgrasp.viz import plots

                        for name, png in plots.plot_run(run_dir / "plots", x, ctx).items():
                            rec.image(f"plots/{name}", png)
            _file_band(res, cfg, cap)
            res.finish("ok")
        except BaseException as e:  # a SoftgraspError is the user's to fix; anything else is a bug: both recorded
            if getattr(e, "partial_result", None) is not None:  # what the failing stage had done
                res.add_partial(e.partial_result, ctx)
            _file_band(res, cfg, cap)
            interrupted = isinstance(e, KeyboardInterrupt)  # SIGINT, or SIGTERM as signals.Terminated
            res.finish("interrupted" if interrupted else "failed", e, signals.reason(e) if interrupted else None)
            raise
        finally:
            if rec is not None:
                with res.timed("recording"):
                    rec.close()
            res.write(run_dir)
    return res.data


def _file_band(res: RunResult, cfg, cap: Capture | None) -> None:
    """result.json ``band``: the crop the view stages read, or why they read the whole image though no
    image was recorded (docs/formats.md); nothing for a recorded run (its images need the whole)."""
    if cap is None or "band" in res.data:
        return
    if cap.crop is not None:
        c = cap.crop
        res.data["band"] = {"crop_px": [c.x0, c.y0, c.x1, c.y1], "fraction": round(float(c.fraction), 6)}
    elif cap.band_reason is not None and not (cfg.recording.enabled and cfg.recording.images):
        res.data["band"] = {"crop_px": None, "fraction": 1.0, "whole_image": cap.band_reason}


def _band_path(cfg, stages: list) -> Capture | None:
    """The capture stage, set to hand the view stages the band's crop when nothing needs the whole
    image (softgrasp/stages/band.py); None when there is no capture stage."""
    cap = next((st for st in stages if isinstance(st, Capture)), None)
    if cap is None:
        return None
    i = stages.index(cap)
    view_stages = stages[i + 1] if i + 1 < len(stages) and isinstance(stages[i + 1], list) else []
    cap.band_reason = band.whole_image_reason(cfg, view_stages, cap)
    if cap.band_reason is None:
        cap.band_stages = band.band_stages(view_stages)
    return cap


def _is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no stream, or a closed one
        return False


def _once(stage, x, ctx: RunContext, res: RunResult, rec: RunRecorder):
    """A run stage: its result (or its input, when it returns None) goes on to the next."""
    with res.timed(stage.name):
        y = stage(x, ctx)
    return _file(x if y is None else y, ctx, res, rec)


def _per_view(stages: list, views: Views, ctx: RunContext, res: RunResult, rec: RunRecorder,
              done: bool = False) -> Silhouettes:
    """View stages, once per captured view, in order (build_pipeline puts them right after the capture);
    ``done``: they have run already (capture.policy=nbv runs them as each view comes)."""
    todo = [] if done else [v for v in views.views if v.status == "captured"]
    # the band path (no image recorded, uniform views): the views go through the stages together
    together = bool(todo) and all("crop" in v.extras for v in todo)
    if together:
        run_together(stages, todo, lambda k, st: res.timed(st.name))
    ran = {id(v) for v in todo}
    for v in views.views:
        if id(v) in ran and not together:
            _one_view(stages, v, res)
        if id(v) in ran and "crop" in v.extras:  # the band path: the whole camera back, the scan's pixels in the image
            band.restore_view(v, ctx.camera)
        with res.timed("recording"):
            log_result(v, rec, ctx)
    _note_unread_backgrounds(stages, views, ctx)
    sil = Silhouettes(views=views.views, cones=[v.cone for v in views.views if v.status == "used"],
                      n_captured=len(views.views), dataset=views.dataset, source=views)
    return _file(sil, ctx, res, rec)


def _note_unread_backgrounds(stages: list, views: Views, ctx: RunContext) -> None:
    """A background pass that the segmentation does not read is said, not silently left: before a wall
    that is not plain, a row's background read beside the edge (segment=redness, color) is not the one
    behind the edge's own pixels, which segment=background unmixes each pixel against (README, issue 12)."""
    seg = next((st for st in stages if getattr(st, "name", "") == "segment"), None)
    if seg is None or getattr(seg, "per_pixel_background", True):
        return
    k = sum(v.background is not None for v in views.views)
    if k:
        ctx.note(f"{k} of {len(views.views)} views have a background pass that segment={_option_of(seg)} does not read: "
                 "segment=background unmixes each pixel against its own background (before a striped wall: red "
                 "prism 0.990 against redness's 0.980, README)")


def _option_of(stage) -> str:
    """The config option a stage was built from (``segment=redness``'s ``redness``), or its class name."""
    from softgrasp.stages.base import SCHEMAS

    target = f"{type(stage).__module__}.{type(stage).__qualname__}"
    for _group, option, schema in SCHEMAS:
        f = schema.__dataclass_fields__.get("_target_")
        if f is not None and f.default == target:
            return option
    return type(stage).__name__


def _sliced(rest: list, sil: Silhouettes, ctx: RunContext, res: RunResult, rec: RunRecorder):
    """The run stages after the view stages, once per slice (softgrasp/stages/slices.py).

    Every slice is scored (:func:`~softgrasp.stages.slices.score_slices`) and the grasp's slice
    chosen; the execute stage runs on that one, the stages after it (metrics) on every slice.  The
    chosen slice's results fill result.json's top-level sections as a single-height run's would;
    ``slices[]`` has every one.
    """
    from softgrasp.stages.evaluate import Metrics

    hand_at = next((k for k, st in enumerate(rest) if st is ctx.hand), len(rest))
    sc = slicing.score_slices(rest[:hand_at], sil, ctx, res.timed)
    if sc.chosen is None:
        res.data["slices"] = sc.rows()
        raise StageError("grasp_score", slicing.describe_failure(sc.slices))
    chosen = sc.slices[sc.chosen]
    for s in sc.slices:
        if s.error is not None:  # in slices[] only, it was easy to miss: a height the run could not read
            ctx.note(f"the slice at {s.z_mm:g} mm failed and the grasp was chosen among the others: {s.error}")
        if s is chosen:
            continue
        if s.error is None:
            slicing.run_slice(s, rest[hand_at + 1:], res.timed)
        for y in s.results:  # the per-view bearing errors of every slice's views
            if isinstance(y, Metrics):
                res.add(y, s.ctx)
    ctx.z_mm, ctx.lean = chosen.z_mm, chosen.ctx.lean
    ctx.truth = chosen.ctx.truth  # the true slice the grasp is on (None without a truth)
    x = None
    for y in chosen.results:  # filed as a single-height run's are, by type
        x = _file(y, ctx, res, rec)
    for st in rest[hand_at:]:
        x = _once(st, x, ctx, res, rec)
        chosen.results.append(x)
    res.data["slices"] = sc.rows()
    res.data["grasp"].update(z_mm=chosen.z_mm, mass_centre_z_mm=sc.z_c, per_slice=sc.per_slice())
    with res.timed("recording"):
        rec.slices(sorted(sc.hulls.items()), slicing.true_stack(chosen.ctx.truth))
        rec.true_mesh(slicing.true_mesh(chosen.ctx.truth))
    return x


@dataclasses.dataclass(frozen=True)
class _NbvRule:
    """What capture.policy=nbv decides with: the run stages up to the grasp score, the stop keys
    (capture.stop), and the edge filter's and the metrics' tolerances the bound reuses."""

    decide: list
    j_tol: float
    theta_tol_deg: float
    min_score_mm: float
    corner_mm: float
    min_turn_deg: float


@dataclasses.dataclass
class _Decision:
    """One nbv decision on the views so far: the bound, whether it settles, and the geometry the
    next choice (and the recording) reads; no grasp yet leaves the geometry empty."""

    why: str
    settled: bool = False
    bound: dict | None = None
    hull: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2)))
    inner: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2)))
    contacts: np.ndarray | None = None
    undecided_xy: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2)))
    inner_ms: float = 0.0  # the inner bound's cost: part of choosing a view, as in bench


def _nbv_rule(cap: Capture, rest: list, ctx: RunContext) -> _NbvRule:
    c = cap.cfg
    at = next((k for k, st in enumerate(rest) if getattr(st, "name", "") == "grasp_score"), None)
    if at is None:
        raise ConfigError("capture.policy", "nbv stops when the grasp is settled: it needs a grasp score (grasp) "
                                            "in pipeline.stages")
    decide = [st for st in rest[:at + 1] if st is not ctx.hand]
    edge_stage = next((st for st in decide if getattr(st, "name", "") == "edge_filter"), None)
    return _NbvRule(decide, float(c.stop.j_tol), float(c.stop.theta_tol_deg), float(c.stop.get("min_score_mm", 0.05)),
                    float(next((getattr(st, "corner_tol_mm") for st in rest if hasattr(st, "corner_tol_mm")), 1.0)),
                    float(getattr(edge_stage, "min_turn_deg", 10.0)))


def _nbv_decision(rule: _NbvRule, views: list[View], ctx: RunContext) -> _Decision:
    """The run stages up to the grasp score on ``views``, then the bounds and the stop test."""
    import time

    from softgrasp.stages import nbv

    grasp, why_not = _decide(rule.decide, views, ctx)
    if grasp is None:
        return _Decision(why=f"no grasp yet ({why_not})")
    edges = grasp.edges
    H = np.asarray(edges.hull.vertices, float)
    tol = float(edges.line_tol_mm) if edges.line_tol_mm else 0.3
    t0 = time.perf_counter()
    inner = nbv.inner_bound(H, edges.hull.lines, tol, sure=edges.real_points)
    inner_ms = 1e3 * (time.perf_counter() - t0)
    corners = nbv.undecided_corners(len(H), edges.evidence, rule.min_turn_deg, H)  # the bound cuts what the score aims at
    bound = nbv.decision_bound(grasp.choice, H, edges.is_real, inner, grasp.criterion, rule.corner_mm, rule.j_tol,
                               corners)
    settled, why = nbv.stop_test(bound, rule.j_tol, rule.theta_tol_deg)
    return _Decision(why, settled, bound, H, inner, grasp.choice.contacts, nbv.corner_points(H, corners), inner_ms)


def _nbv_choice(d: _Decision, apex: np.ndarray, cand: np.ndarray, order: list[int]) -> tuple[np.ndarray, int, float]:
    """(every candidate's score, the index in ``cand`` of the one to take, ms it took): the best score,
    ties to the one farthest in bearing from the views taken; all 0 without a grasp yet."""
    import time

    from softgrasp.stages import nbv

    t0 = time.perf_counter()
    sc = (nbv.score_candidates(apex[cand], d.hull, d.inner, d.contacts, d.undecided_xy) if d.contacts is not None
          else np.zeros(len(cand)))
    pick = int(np.argmax(sc + 1e-6 * _bearing_gap(apex, cand, order)))
    return sc, pick, 1e3 * (time.perf_counter() - t0) + d.inner_ms


def _nbv(cap: Capture, view_stages: list, rest: list, ctx: RunContext, res: RunResult,
         rec: RunRecorder) -> Silhouettes:
    """``capture.policy=nbv``: a few spread views, then each next one chosen among the candidates (the
    rig's ``planned_poses(n)``) where it can still move the grasp, until the grasp is settled or at
    ``capture.max_views`` (the rule: softgrasp/stages/nbv.py).  Each view goes through the view stages as
    it comes; the run stages up to the grasp score run on the views so far to decide (their results are
    not filed: the run's own stages run after this, on the views taken, as in a uniform run).
    result.json ``nbv`` lists the views in the order taken, each one's score and the bound after it."""
    from softgrasp.stages import nbv

    rule = _nbv_rule(cap, rest, ctx)
    rig = cap.build_rig(ctx)
    if not getattr(rig, "chooses_poses", False):
        raise ConfigError("capture.policy", f"nbv takes the views in an order it chooses: {type(rig).__name__} cannot "
                                            "(capture=sim, mujoco, replay and opencv with an arm can; use capture.policy=uniform)")
    caps: list[ViewCapture] = []
    views: list[View] = []
    order, scores, steps, choose_ms = [], [], [], []
    seen: list[dict] = []  # each decision's geometry, for the recording (RunRecorder.nbv_steps)
    with rig:
        try:
            cands = rig.planned_poses(cap.n)
            N = len(cands)
            max_views = min(N, int(cap.cfg.max_views) if cap.cfg.get("max_views") is not None else N)
            ctx.truth, ctx.z_mm, ctx.camera = rig.truth, float(rig.grasp_plane_z_mm), rig.camera_model
            apex = np.array([[p.x_mm, p.y_mm] for p in cands], float).reshape(-1, 2)

            def take(i: int, score) -> None:
                with res.timed("capture"):
                    cp = capture_one(rig, i, cands[i], cap.retries)
                v = cap.view_of(cp, rig)
                caps.append(cp)
                views.append(v)
                if v.status == "captured":
                    _one_view(view_stages, v, res)
                order.append(i)
                scores.append(score)

            for i in nbv.spread_indices(N, min(int(cap.cfg.nbv.initial_views), N, max_views)):
                take(i, None)
            while True:
                with res.timed("nbv"):
                    d = _nbv_decision(rule, views, ctx)
                    steps.append({"views": len(order), **_bound_row(d.bound), "why": d.why})
                    seen.append({"views": len(order), "hull": d.hull, "inner": d.inner,
                                 "J_bound": steps[-1]["J_bound"], "why": d.why})
                    if d.settled:
                        reason = d.why
                        break
                    if len(order) >= max_views:  # max_views <= the candidates: some are always left before it
                        reason = f"max_views {max_views} reached, not settled: {d.why}"
                        break
                    cand = np.setdiff1d(np.arange(N), order)
                    sc, pick, ms = _nbv_choice(d, apex, cand, order)
                    choose_ms.append(ms)
                    seen[-1].update(candidates=apex[cand], candidate_ids=cand, scores=sc, pick=int(cand[pick]))
                    if steps[-1]["J_bound"] is not None and sc[pick] < rule.min_score_mm:
                        # every view left is tangent to both bounds near what the grasp depends on: they
                        # would add views, not evidence (the bound is where these views can take it)
                        reason = (f"stalled, not settled: the best candidate view scores {sc[pick]:.3g} mm, below "
                                  f"capture.stop.min_score_mm {rule.min_score_mm:g}: no view left can cut the hull "
                                  f"near the contacts or an undecided corner; {d.why}")
                        seen[-1].pop("pick")
                        break
                take(int(cand[pick]), float(sc[pick]))
        except BaseException as e:
            e.partial_result = cap._views(caps, rig, views=views, n_asked=len(views))
            raise
    cap.into_context(rig, caps, ctx)
    ctx.note(f"capture.policy=nbv: {len(order)} of {N} candidate views taken; {reason}")
    res.data["nbv"] = {"order": order, "scores": scores, "bound": steps, "stop_reason": reason,
                       "views_taken": len(order), "candidates": N, "max_views": max_views,
                       "j_tol": rule.j_tol, "theta_tol_deg": rule.theta_tol_deg,
                       "choose_ms_median": float(np.median(choose_ms)) if choose_ms else None}
    rec.view_order(order)  # the view timeline in the order taken
    got = _file(cap._views(caps, rig, views=views, n_asked=len(views)), ctx, res, rec)
    with res.timed("recording"):
        rec.nbv_steps(float(ctx.z_mm), seen, apex)
    return _per_view(view_stages, got, ctx, res, rec, done=True)


def _decide(stages: list, views: list[View], ctx: RunContext):
    """(the Grasp, None) of the run stages up to the grasp score on ``views``, or (None, why) when they
    fail; in a copy of the context (their notes are not the run's)."""
    from softgrasp.stages.base import upstream
    from softgrasp.stages.grasp_score import Grasp

    x = Silhouettes(views=views, cones=[v.cone for v in views if v.status == "used"], n_captured=len(views))
    tmp = dataclasses.replace(ctx, notes=[], explain=False)
    try:
        for st in stages:
            y = st(x, tmp)
            x = x if y is None else y
    except SoftgraspError as e:
        return None, str(e).split(";")[0]
    g = upstream(x, Grasp)
    return (g, None) if g is not None else (None, "no grasp")


def _bound_row(bound: dict | None) -> dict:
    """A decision bound as result.json keeps it (null where infinite)."""
    keys = ("J_bound", "theta_bound_deg", "J_spread", "inner_area_fraction")
    if bound is None:
        return {k: None for k in keys} | {"flat": None}
    return {k: (float(bound[k]) if np.isfinite(bound[k]) else None) for k in keys} | {"flat": bool(bound["flat"])}


def _bearing_gap(apex: np.ndarray, cand: np.ndarray, taken: list[int]) -> np.ndarray:
    """Each candidate's bearing distance (rad) to the nearest view taken, about the candidates' centre."""
    c = apex.mean(axis=0)
    ang = np.arctan2(apex[:, 1] - c[1], apex[:, 0] - c[0])
    d = np.abs((ang[cand][:, None] - ang[np.asarray(taken)][None, :] + np.pi) % (2 * np.pi) - np.pi)
    return d.min(axis=1)


def _file(y, ctx: RunContext, res: RunResult, rec: RunRecorder):
    """A result into result.json and run.rrd, each by its type."""
    res.add(y, ctx)
    with res.timed("recording"):
        log_result(y, rec, ctx)
    return y


def _one_view(stages: list, v: View, res: RunResult) -> None:
    """One view through the view stages; a StageError skips it, with the stage and the reason."""
    try:
        for st in stages:
            with res.timed(st.name):
                v.attach(st(v))
    except StageError as e:
        v.status, v.error = "skipped", str(e)
        return
    settle_view(v)
