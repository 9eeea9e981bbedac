"""The stage protocol: what every stage of a run is, how it is built from config, what it sees.

A stage is a small class built by :func:`build_stage` (``hydra.utils.instantiate``) from its
config node.  Two kinds:

* a **view stage** (:class:`ViewStage`) is called once per captured view with that
  :class:`View` and returns its typed result (``Segmentation``, ``ScanResult``, ``Cone``, or
  ``None`` for a stage that only looks); the pipeline attaches the result to the view by its
  type, so the next view stage reads it (``view.segmentation``, ``view.scan``, ``view.cone``).
  A :class:`~softgrasp.errors.StageError` skips that view, recorded with the stage and reason.
* a **run stage** (:class:`RunStage`) is called once with the previous stage's typed result and
  the :class:`RunContext`; ``None`` passes the input on unchanged (a logging stage).

A built-in stage is a dataclass whose fields are its config keys: :func:`register` derives the
typed schema from those fields and stores it in Hydra's ConfigStore as ``<group>/<option>_schema``,
so ``conf/<group>/<option>.yaml`` extends it (a misspelt key or a wrong type is refused at
composition) and the checks a type cannot express live in the class's ``__post_init__``.
See docs/extending.md for a lab's own stage.
"""

from __future__ import annotations

import dataclasses
import inspect
import typing
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar

import numpy as np

from softgrasp.errors import ConfigError

__all__ = ["View", "RunContext", "Stage", "ViewStage", "RunStage", "register", "build_stage", "upstream", "SCHEMAS"]

SCHEMAS: list[tuple[str, str, type]] = []  # (group, option, schema dataclass), stored by register_configs


@dataclass
class View:
    """One captured view, as a view stage sees it; the per-view results are attached as they come.

    ``image`` is BGR uint8 (H, W, 3); ``background`` the empty scene at that pose (or None);
    ``pose`` the camera pose the rig reports (world mm, yaw in degrees CCW from +x);
    ``camera`` the camera model; ``index`` the view number (0-based, in capture order).
    """

    index: int
    image: np.ndarray | None
    pose: Any  # softgrasp.hardware.base.Pose
    camera: Any  # softgrasp.camera.model.CameraModel
    background: np.ndarray | None = None
    planned: Any = None  # the pose asked for
    status: str = "captured"  # captured | used | skipped (set by the pipeline)
    error: str | None = None
    segmentation: Any = None
    scan: Any = None
    cone: Any = None
    extras: dict = field(default_factory=dict)  # what a lab's view stage wants to keep

    def attach(self, result: Any) -> None:
        """Keep a view stage's result under the name of its type (None: nothing to keep)."""
        from softgrasp.stages.cones import Cone
        from softgrasp.stages.scan import ScanResult
        from softgrasp.stages.segment import Segmentation

        if result is None:
            return
        for kind, attr in ((Segmentation, "segmentation"), (ScanResult, "scan"), (Cone, "cone")):
            if isinstance(result, kind):
                setattr(self, attr, result)
                return
        self.extras[type(result).__name__] = result


@dataclass
class RunContext:
    """What every stage may know about the run besides its input: set once, read by all.

    camera: the camera model; z_mm: the grasp plane's height (world mm); truth: the true
    object (a simulation or a dataset recorded with it; None for a real rig); seed: the run's
    seed; true_poses: view → the camera's true pose where the rig knows it; notes: what the
    reader of result.json should know (stages append); hand: the execute stage's hand (its
    geometry decides which grasps are feasible); capture: the capture config node.
    """

    camera: Any
    z_mm: float
    seed: int
    truth: Any = None
    scene_object: Any = None  # what object= describes (a simulation renders it), built when needed
    true_poses: dict[int, Any] | None = None
    notes: list[str] = field(default_factory=list)
    hand: Any = None
    capture: Any = None
    progress: bool = False  # show a progress bar over the views
    lean: Any = None  # slices: outward directions (K, 2) -> the boundary's lean there, deg (stages/slices.py)
    #: whether a failing or doubtful check works out why (a view left out, a common turn: up to ~0.1 s of
    #: hulls); off where the stages run only to decide (capture.policy=nbv's decisions), whose notes and
    #: messages no reader sees
    explain: bool = True

    def note(self, text: str) -> None:
        self.notes.append(text)


class Stage:
    """Base of every stage; ``name`` is its key in result.json's ``timings_ms``."""

    name: ClassVar[str] = "stage"
    per_view: ClassVar[bool] = False


class ViewStage(Stage):
    """Called once per view: ``stage(view) -> result | None``."""

    per_view: ClassVar[bool] = True
    #: True when the stage's result near the scan band depends only on pixels within its own reach of
    #: the band (the scan's window, the morphology's disks): it may then be handed the crop around the
    #: band instead of the whole image (the band path, softgrasp/stages/band.py).  False: it reads the
    #: whole image (a statistic over every pixel), and a run with it renders and reads the whole image.
    band_ok: ClassVar[bool] = False
    #: ``batch(views) -> [result or StageError, ...]``: the stage of many views at once, each view's
    #: result what ``stage(view)`` gives (the band path runs the views together: :func:`run_together`);
    #: None: view by view
    batch: ClassVar[Any] = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        # a subclass that reads the view its own way (its own __call__) says band_ok itself, or is
        # handed the whole image: a lab's RednessSegment with a global statistic must not get the crop
        if "__call__" in cls.__dict__ and "band_ok" not in cls.__dict__:
            cls.band_ok = False

    def __call__(self, view: View) -> Any:  # pragma: no cover - the protocol
        raise NotImplementedError


def settle_view(v: View) -> None:
    """A view through every view stage: used with its cone, else skipped saying why."""
    v.status = "used" if v.cone is not None else "skipped"
    if v.cone is None:
        v.error = "no silhouette cone: the view stages gave none (is a cones stage in pipeline.stages?)"


def by_camera(views: list[View], missing) -> tuple[list, list[list[int]]]:
    """For a stage's ``batch``: one slot a view, holding ``missing(view)`` (a StageError) where the view
    lacks the stage's input (else None, to fill), and the other views' indices grouped by camera model
    (one call of the batched function each)."""
    out: list = [None] * len(views)
    groups: dict[int, list[int]] = {}
    for k, v in enumerate(views):
        err = missing(v)
        if err is not None:
            out[k] = err
        else:
            groups.setdefault(id(v.camera), []).append(k)
    return out, list(groups.values())


def batch_of(stage) -> Any:
    """The stage's ``batch`` when it is the one that goes with the ``__call__`` that runs (both from
    the same class), else None: a subclass or a mixin that reads the view its own way is called view by
    view, and an attribute that happens to be named ``batch`` (a config key) is not called."""
    b = getattr(stage, "batch", None)
    if not callable(b):
        return None
    mro = type(stage).__mro__
    own_b = next((c for c in mro if "batch" in c.__dict__), None)
    own_c = next((c for c in mro if "__call__" in c.__dict__), None)
    return b if own_b is own_c else None


def run_together(stages: list, views: list[View], timed=None) -> None:
    """The view stages over all ``views``, one stage at a time: a stage with a ``batch``
    (:func:`batch_of`) takes them all in one call, the others view by view.  Each view ends as
    running the stages one view at a time leaves it: the results attached, or skipped with a
    StageError's message (the later stages do not see it), then used or skipped by its cone
    (:func:`settle_view`).  ``timed(k, stage)``: a context manager around stage k's calls (the run's
    timings, the bench's)."""
    from contextlib import nullcontext

    from softgrasp.errors import StageError

    active = list(views)
    for k, st in enumerate(stages):
        with timed(k, st) if timed is not None else nullcontext():
            batch = batch_of(st)
            outs = None
            if batch is not None:
                try:
                    outs = batch(active)
                except StageError:  # a batch that refuses them all: each view says for itself
                    outs = None
                else:
                    if len(outs) != len(active):
                        raise RuntimeError(f"{type(st).__name__}.batch returned {len(outs)} results for "
                                           f"{len(active)} views")
            if outs is None:
                outs = []
                for v in active:
                    try:
                        outs.append(st(v))
                    except StageError as e:
                        outs.append(e)
        kept = []
        for v, r in zip(active, outs):
            if isinstance(r, StageError):
                v.status, v.error = "skipped", str(r)
            else:
                v.attach(r)
                kept.append(v)
        active = kept
    for v in active:
        settle_view(v)


class RunStage(Stage):
    """Called once per run: ``stage(x, ctx) -> result | None`` (None passes ``x`` on)."""

    def __call__(self, x: Any, ctx: RunContext) -> Any:  # pragma: no cover - the protocol
        raise NotImplementedError


def upstream(x: Any, kind: type) -> Any:
    """The nearest result of type ``kind`` along ``x``'s chain of inputs (``x.source``), or None.

    Each typed result keeps the result it was made from, so a late stage (metrics) reaches the
    grasp, the hull and the silhouettes however many pass-through stages were inserted.
    """
    seen = 0
    while x is not None and seen < 64:
        if isinstance(x, kind):
            return x
        x, seen = getattr(x, "source", None), seen + 1
    return None


# ----------------------------------------------------------------- the schema
def register(group: str, option: str) -> Callable[[type], type]:
    """Class decorator: the dataclass's fields become the typed schema ``<group>/<option>_schema``.

    The schema is the class's init fields plus ``_target_`` (the class's import path); it is
    stored in the ConfigStore by ``softgrasp.config.register_configs``.
    """

    def deco(cls: type) -> type:
        hints = typing.get_type_hints(cls)
        target = f"{cls.__module__}.{cls.__qualname__}"
        specs: list[tuple] = [("_target_", str, field(default=target))]
        for f in dataclasses.fields(cls):
            if not f.init:
                continue
            d = (field(default_factory=f.default_factory) if f.default_factory is not dataclasses.MISSING
                 else field(default=f.default))
            specs.append((f.name, _omegaconf_type(hints[f.name]), d))
        schema = dataclasses.make_dataclass(f"{cls.__name__}Schema", specs)
        SCHEMAS.append((group, option, schema))
        return cls

    return deco


def _omegaconf_type(tp):
    """A field type OmegaConf can hold (a Literal becomes the type of its values)."""
    if typing.get_origin(tp) is typing.Literal:
        return type(typing.get_args(tp)[0])
    return tp


# ----------------------------------------------------------------- building
def _import_target(target: Any, key: str):
    from hydra.utils import get_object

    if not isinstance(target, str) or not target:
        raise ConfigError(f"{key}._target_", f"need a 'package.module.Class' string, got {target!r}")
    try:
        return get_object(target)
    except Exception as e:  # noqa: BLE001 - whatever import raised, the key is the user's
        cause = e.__cause__ or e
        raise ConfigError(f"{key}._target_", f"cannot import {target!r}: {type(cause).__name__}: "
                                             f"{str(cause).splitlines()[0] if str(cause) else ''}") from None


def _params(cls) -> list[str] | None:
    """The keyword arguments ``cls`` takes; None when it takes any (``**kwargs``) or cannot be read."""
    try:
        params = inspect.signature(cls).parameters.values()
    except (TypeError, ValueError):
        return None
    if any(p.kind == p.VAR_KEYWORD for p in params):
        return None
    return [p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]


def _accepted(cls, kwargs: dict) -> tuple[dict, list[str]]:
    """The keys ``cls`` takes (all of them when it takes ``**kwargs``) and the ones it does not."""
    names = _params(cls)
    if names is None:
        return kwargs, []
    return {k: v for k, v in kwargs.items() if k in names}, [k for k in kwargs if k not in names]


def build_stage(node: Any, key: str, kind: type = Stage, ctx: RunContext | None = None) -> Any:
    """Instantiate the stage configured at ``key`` (a config node with ``_target_``).

    A lab's class replacing a built-in one (``segment._target_=mylab.MySegment``) receives the
    keys its constructor takes; the built-in option's keys it does not take are left out with
    a note in result.json (``ctx.notes``).  Refused in one line naming the key: a ``_target_``
    that does not import, a constructor that refuses its keys, an object that is not a
    ``kind`` (or, for a class outside softgrasp, has no ``__call__``).
    """
    from omegaconf import DictConfig, OmegaConf

    schema_keys: set[str] = set()
    if isinstance(node, DictConfig):
        schema = OmegaConf.get_type(node)
        if dataclasses.is_dataclass(schema):
            schema_keys = {f.name for f in dataclasses.fields(schema)}
        node = OmegaConf.to_container(node, resolve=True)
    if not isinstance(node, dict) or "_target_" not in node:
        raise ConfigError(key, f"a stage needs a config node with a '_target_', got {node!r}")
    kwargs = {k: v for k, v in node.items() if k != "_target_"}
    cls = _import_target(node["_target_"], key)
    kwargs, dropped = _accepted(cls, kwargs)
    typos = [k for k in dropped if k not in schema_keys]
    if typos:  # a key the user added for this class, which it does not take
        raise ConfigError(f"{key}.{typos[0]}", f"{node['_target_']} takes no argument {typos[0]!r} "
                                               f"(it takes: {', '.join(_params(cls) or []) or 'nothing'})")
    if dropped and ctx is not None:
        ctx.note(f"{key}: {node['_target_']} takes no {', '.join(dropped)} (keys of the option it replaces): "
                 "not passed")
    try:
        obj = _construct(cls, node["_target_"], kwargs)
    except ConfigError as e:
        raise ConfigError(f"{key}.{e.key}", str(e).split(": ", 1)[1]) from None
    except Exception as e:  # noqa: BLE001 - the constructor refused its keys
        cause = e.__cause__ or e
        if isinstance(cause, ConfigError):
            raise ConfigError(f"{key}.{cause.key}", str(cause).split(": ", 1)[1]) from None
        raise ConfigError(key, f"{node['_target_']}(...) failed: {type(cause).__name__}: "
                               f"{str(cause).splitlines()[0] if str(cause) else ''}") from None
    ok = isinstance(obj, kind) if not _is_foreign(obj) else callable(obj)
    if not ok:
        raise ConfigError(f"{key}._target_", f"{node['_target_']} is a {type(obj).__name__}, not a "
                                             f"{kind.__name__} (a class with __call__)")
    return obj


_HYDRA_KEYS = frozenset({"_target_", "_args_", "_partial_", "_convert_", "_recursive_"})


def _plain(v: Any) -> bool:
    """Nothing in ``v`` (resolved containers) that Hydra's instantiate would act on: no nested node with a
    ``_target_`` or another of its keys."""
    if isinstance(v, dict):
        return not (_HYDRA_KEYS & v.keys()) and all(_plain(x) for x in v.values())
    if isinstance(v, list):
        return all(_plain(x) for x in v)
    return True


def _construct(cls: type, target: str, kwargs: dict) -> Any:
    """``instantiate({"_target_": target, **kwargs}, _convert_="all")``: with keys already resolved into plain
    containers that is ``cls(**kwargs)``, without instantiate's round trip through OmegaConf (~1.5 ms a stage,
    15 ms a run); keys that instantiate would act on go through it.  A constructor's exception is raised as
    instantiate raises it (an InstantiationException from it)."""
    if not _plain(kwargs):
        from hydra.utils import instantiate

        return instantiate({"_target_": target, **kwargs}, _convert_="all")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except Exception as e:
        from hydra.errors import InstantiationException

        raise InstantiationException(f"Error in call to target '{target}':\n{e!r}") from e


def _is_foreign(obj: Any) -> bool:
    """A stage from outside softgrasp need not subclass our bases: the protocol is duck-typed."""
    return not type(obj).__module__.startswith("softgrasp.")


def is_view_stage(stage: Any) -> bool:
    """A view stage: ``per_view`` true (our bases set it; a lab's class sets it or subclasses ViewStage)."""
    return bool(getattr(stage, "per_view", False))


def stage_name(stage: Any, fallback: str) -> str:
    """Its key in ``timings_ms``: the class's ``name``, else the config key it was built from."""
    name = getattr(stage, "name", None)
    return name if isinstance(name, str) and name and name != "stage" else fallback
