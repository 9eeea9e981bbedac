"""build_stage constructs a stage from its resolved keys directly (softgrasp/stages/base.py ``_construct``): the
same object Hydra's instantiate builds from the same node, for every built-in option, and the same errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hydra.utils import instantiate
from omegaconf import OmegaConf

from softgrasp.compose import compose_config
from softgrasp.errors import ConfigError
from softgrasp.stages import base
from softgrasp.stages.base import build_stage

OPTIONS = [[], ["segment=background"], ["segment=color"], ["scan=binary"], ["scan=crossing"], ["execute=mujoco"],
           ["execute=dryrun", "recording=off"], ["object=frustum", "capture.heights_mm=[30,60]"], ["pipeline=oracle"]]


def _same(a, b) -> bool:
    if type(a) is not type(b):
        return False
    if dataclasses.is_dataclass(a):
        return all(_same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return a == b


@pytest.mark.parametrize("overrides", OPTIONS, ids=lambda o: " ".join(o) or "default")
def test_every_built_in_stage_is_what_instantiate_builds(overrides):
    cfg = compose_config(overrides)
    built = 0
    for key in cfg.pipeline.stages:
        node = cfg[key]
        target = node.get("_target_")
        if target is None or "Rig" in target or "rig" in target.lower():
            continue  # the capture's rig is a factory (functools.partial), not built here
        ours = build_stage(node, key)
        plain = {k: v for k, v in OmegaConf.to_container(node, resolve=True).items() if k != "_target_"}
        kwargs, _ = base._accepted(base._import_target(target, key), plain)
        want = instantiate({"_target_": target, **kwargs}, _convert_="all")
        assert _same(ours, want), key
        built += 1
    assert built >= 3


class _Refuses:
    def __init__(self, x: int = 0) -> None:
        if x < 0:
            raise ValueError("x must be >= 0") from KeyError("inner")
        self.x = x


class _ConfigRefuses:
    def __init__(self, x: int = 0) -> None:
        raise ConfigError("x", "is not for this rig")


def test_a_refusing_constructor_fails_as_through_instantiate(monkeypatch):
    node = {"_target_": f"{__name__}._Refuses", "x": -1}
    with pytest.raises(ConfigError) as got:
        build_stage(node, "segment")
    monkeypatch.setattr(base, "_plain", lambda v: False)  # the same node through instantiate
    with pytest.raises(ConfigError) as want:
        build_stage(node, "segment")
    assert str(got.value) == str(want.value) and "x must be >= 0" in str(got.value)
    monkeypatch.undo()
    node = {"_target_": f"{__name__}._ConfigRefuses", "x": 1}
    with pytest.raises(ConfigError) as got:
        build_stage(node, "segment")
    monkeypatch.setattr(base, "_plain", lambda v: False)
    with pytest.raises(ConfigError) as want:
        build_stage(node, "segment")
    assert str(got.value) == str(want.value) == "config key 'segment.x': is not for this rig"


def test_nested_targets_still_go_through_instantiate():
    assert not base._plain({"inner": {"_target_": "collections.OrderedDict"}})
    assert not base._plain({"xs": [1, {"_partial_": True}]})
    assert base._plain({"xs": [1, 2.0, "a", {"k": [None]}]})
