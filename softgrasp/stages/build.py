"""Build a run's stages from ``pipeline.stages``: each entry a config key naming a stage node, or
an inline node with its own ``_target_``.

The capture entry is special only in what it builds: its ``_target_`` names a *rig*
(:class:`~softgrasp.hardware.base.CaptureRig`), which the :class:`~softgrasp.stages.capture.Capture`
stage drives.  Consecutive view stages are grouped into one list: the pipeline runs each list
once per view.
"""

from __future__ import annotations

import functools

from typing import Any

from hydra.utils import get_class
from omegaconf import DictConfig, OmegaConf

from softgrasp.errors import ConfigError
from softgrasp.hardware.base import CaptureRig
from softgrasp.objects import build_object
from softgrasp.stages.base import RunContext, build_stage, is_view_stage, stage_name
from softgrasp.stages.capture import Capture

__all__ = ["build_pipeline", "build_capture"]


def _node(cfg, entry: Any, i: int) -> tuple[str, Any]:
    """(the key to name in errors, the stage's node) of one ``pipeline.stages`` entry."""
    if isinstance(entry, str):
        if entry not in cfg:
            raise ConfigError(f"pipeline.stages[{i}]", f"no config node {entry!r} (the stages are keys of the "
                                                       "config, e.g. segment, scan, or inline {_target_: ...} nodes)")
        return entry, cfg[entry]
    if isinstance(entry, (dict, DictConfig)):
        return f"pipeline.stages[{i}]", entry
    raise ConfigError(f"pipeline.stages[{i}]", f"need a config key or a node with a _target_, got {entry!r}")


def _capture(cfg, node, key: str) -> Capture | None:
    """The capture stage when ``node``'s ``_target_`` is a rig, else None."""
    target = node.get("_target_") if isinstance(node, (dict, DictConfig)) else None
    try:
        cls = get_class(target) if isinstance(target, str) else None
    except Exception:  # noqa: BLE001 - not a class: build_stage says why, naming the key
        return None
    if not (isinstance(cls, type) and issubclass(cls, CaptureRig)):
        return None
    factory = functools.partial(cls)  # what instantiate(..., _partial_=True) gives, without its round trip
    stage = Capture(factory, node, cfg.noise, int(cfg.n), int(cfg.capture.retries))
    stage.needs_scene_object = bool(cls.needs_scene_object)
    return stage


def build_pipeline(cfg, ctx: RunContext) -> list:
    """The run's steps: run stages, and lists of consecutive view stages (run once per view).

    Also fills the context with what the stages need from each other: the scene object (built
    only when a stage or the rig renders or uses it) and the hand (the execute stage: its
    geometry decides which grasps the grasp stage may choose).
    """
    entries = cfg.pipeline.stages
    if not OmegaConf.is_list(entries) and not isinstance(entries, (list, tuple)):
        raise ConfigError("pipeline.stages", f"must be a list of stages (config keys or {{_target_: ...}}), got "
                                             f"{entries!r}")
    if not entries:
        raise ConfigError("pipeline.stages", "is empty: a run needs at least one stage")
    built, keys = [], []
    for i, entry in enumerate(entries):
        key, node = _node(cfg, entry, i)
        keys.append((key, node))
        stage = _capture(cfg, node, key) or build_stage(node, key, ctx=ctx)
        try:  # its key in timings_ms: the class's name, else the config key (a lab's class may have none)
            stage.name = stage_name(stage, key)
        except AttributeError:  # pragma: no cover - a class that forbids new attributes
            pass
        built.append(stage)
    if any(getattr(s, "needs_scene_object", False) for s in built):
        ctx.scene_object = build_object(cfg.object)
    ctx.hand = next((s for s in built if callable(getattr(s, "feasible", None))), None)
    steps: list = []
    for (key, _), s in zip(keys, built):
        if is_view_stage(s):
            if not steps or not (isinstance(steps[-1], list) or isinstance(steps[-1], Capture)):
                raise ConfigError(key, f"{type(s).__name__} is a view stage (called once per view): in "
                                       "pipeline.stages it must stand in the block right after the capture")
            if not isinstance(steps[-1], list):
                steps.append([])
            steps[-1].append(s)
        else:
            steps.append(s)
    return steps



def build_capture(cfg) -> Capture:
    """The capture stage of ``cfg.capture`` alone (for ``record``: the views without perception)."""
    stage = _capture(cfg, cfg.capture, "capture")
    if stage is None:
        raise ConfigError("capture._target_", f"{cfg.capture.get('_target_')!r} is not a capture rig "
                                              "(a softgrasp.hardware.base.CaptureRig)")
    return stage
