"""One run: config in, the configured stages in order, result.json and run.rrd out.

The stages and their order come from ``pipeline.stages`` (conf/pipeline/*.yaml): each entry
names a config node with a ``_target_`` (or is such a node).  This module only composes them:
it builds them, runs the view stages once per view and the others once, times each, and hands
every typed result to the result (result.json) and to the recorder (run.rrd), which file it by
its type.  Whatever happens, result.json says how the run ended and run.rrd keeps what was logged.
"""

from __future__ import annotations

import sys
from pathlib import Path


from softgrasp.camera.model import build_camera
from softgrasp.config import validate
from softgrasp.errors import StageError
from softgrasp.results import RunResult
from softgrasp.stages.base import RunContext, View
from softgrasp.stages.build import build_pipeline
from softgrasp.stages.capture import Views
from softgrasp.stages import slices as slicing
from softgrasp.stages.cones import Silhouettes
from softgrasp.sweeps import signals
from softgrasp.viz import plots
from softgrasp.viz.recording import RERUN_VERSION, RunRecorder, log_result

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
    res, rec, ctx = RunResult(RERUN_VERSION), None, None
    with signals.in_run():  # SIGINT / SIGTERM raise only among the stages: never while result.json is written
        try:
            with signals.catching():
                validate(cfg)
                ctx = RunContext(camera=None, z_mm=float(cfg.capture.grasp_plane_z_mm), seed=int(cfg.seed),
                                 capture=cfg.capture, progress=bool(progress) and _is_terminal(sys.stderr))
                res.identify(cfg, ctx)
                rec = RunRecorder(run_dir / "run.rrd", res.run_id, enabled=bool(cfg.recording.enabled),
                                  images=bool(cfg.recording.images))
                with res.timed("setup"):
                    ctx.camera = build_camera(cfg)
                    stages = build_pipeline(cfg, ctx)
                x = None
                for i, step in enumerate(stages):
                    if not isinstance(step, list):
                        x = _once(step, x, ctx, res, rec)
                        continue
                    x = _per_view(step, x, ctx, res, rec)
                    if slicing.needs_slices(x, ctx):  # views at several heights: the rest once per slice
                        x = _sliced(stages[i + 1:], x, ctx, res, rec)
                        break
                if cfg.recording.plots:
                    with res.timed("plots"):
                        for name, png in plots.plot_run(run_dir / "plots", x, ctx).items():
                            rec.image(f"plots/{name}", png)
            res.finish("ok")
        except BaseException as e:  # a SoftgraspError is the user's to fix; anything else is a bug: both recorded
            if getattr(e, "partial_result", None) is not None:  # what the failing stage had done
                res.add_partial(e.partial_result, ctx)
            interrupted = isinstance(e, KeyboardInterrupt)  # SIGINT, or SIGTERM as signals.Terminated
            res.finish("interrupted" if interrupted else "failed", e, signals.reason(e) if interrupted else None)
            raise
        finally:
            if rec is not None:
                with res.timed("recording"):
                    rec.close()
            res.write(run_dir)
    return res.data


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


def _per_view(stages: list, views: Views, ctx: RunContext, res: RunResult, rec: RunRecorder) -> Silhouettes:
    """View stages, once per captured view, in order (build_pipeline puts them right after the capture)."""
    for v in views.views:
        if v.status == "captured":
            _one_view(stages, v, res)
        with res.timed("recording"):
            log_result(v, rec, ctx)
    sil = Silhouettes(views=views.views, cones=[v.cone for v in views.views if v.status == "used"],
                      n_captured=len(views.views), dataset=views.dataset, source=views)
    return _file(sil, ctx, res, rec)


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
    return x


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
    v.status = "used" if v.cone is not None else "skipped"
    if v.cone is None:
        v.error = "no silhouette cone: the view stages gave none (is a cones stage in pipeline.stages?)"
