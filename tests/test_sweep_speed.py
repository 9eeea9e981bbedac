"""Issue 17: a sweep's job configs composed once per choice of config groups (softgrasp/sweeps/compose_cache.py).

The reference is Hydra's own composition of each job (``ConfigLoaderImpl.load_sweep_config`` as Hydra
ships it), compared key for key (YAML of the whole config, the hydra node included) and by the
struct flag; errors must be Hydra's too.
"""

from __future__ import annotations

import pytest
from hydra import initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.errors import ConfigCompositionException
from hydra.types import RunMode
from omegaconf import OmegaConf

from softgrasp.compose import config_dir
from softgrasp.config import register_configs
from softgrasp.sweeps import compose_cache as cc

JOBS = [
    ["object=frustum", "k2=0.02", "seed=3"],
    ["object.pose.yaw_deg=17", "n=12"],
    ["noise=paper", "+extra_key=1"],
    ["capture.heights_mm=[30,60]", "object=frustum"],
    ["k2=0.001"],
    ["recording=off", "execute=dryrun", "k2=0.5", "object.pose.yaw_deg=3"],
    ["k2=0.001", "object=frustum"],  # the same groups as the first job, other values: from the cache
    ["segment.red_threshold=55", "capture.path.radius_mm=210", "noise.pixel_sigma=1.5"],
    ["~k1"],  # a delete: Hydra's own path
    ["k1=3", "~k1"],  # order matters: Hydra's own path
    ["k2=0.1", "k2=0.2"],  # the same key twice: the last wins, as in Hydra
    ["+extra={a: 1}", "extra.a=2"],  # a key inside another
    ["hydra.job.name=x", "k2=0.3"],
]


@pytest.fixture(scope="module")
def loader_and_master():
    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        loader = GlobalHydra.instance().config_loader()
        master = loader.load_configuration("config", overrides=["hydra/launcher=cores", "hydra.sweep.dir=/tmp/x"],
                                           run_mode=RunMode.MULTIRUN)
        yield loader, master
    GlobalHydra.instance().clear()


@pytest.mark.parametrize("job", JOBS, ids=lambda j: " ".join(j))
def test_a_cached_composition_is_hydras(job, loader_and_master):
    loader, master = loader_and_master
    want = cc._ORIGINAL(loader, master, list(job))
    for _ in range(2):  # cold, then from the cache
        got = cc.load_sweep_config(loader, master, list(job))
        assert OmegaConf.to_yaml(got) == OmegaConf.to_yaml(want)
        assert OmegaConf.is_struct(got) == OmegaConf.is_struct(want)
        assert list(got.hydra.overrides.task) == [o for o in job if not o.startswith("hydra")]


def test_a_cached_config_is_a_copy(loader_and_master):
    loader, master = loader_and_master
    a = cc.load_sweep_config(loader, master, ["k2=0.25"])
    a.k1 = 123.0  # an existing key: allowed on the struct config
    b = cc.load_sweep_config(loader, master, ["k2=0.25"])
    assert b.k1 == 1.0 and b.k2 == 0.25


@pytest.mark.parametrize("job", [["k2=abc"], ["nosuchkey=1"], ["object=nosuch", "k2=0.1"], ["n=[1,2]"], ["~nosuch"]])
def test_a_bad_override_fails_as_hydra_fails_it(job, loader_and_master):
    loader, master = loader_and_master
    with pytest.raises(ConfigCompositionException) as want:
        cc._ORIGINAL(loader, master, list(job))
    with pytest.raises(ConfigCompositionException) as got:
        cc.load_sweep_config(loader, master, list(job))
    assert str(got.value) == str(want.value)


def test_the_groups_are_composed_once(loader_and_master, monkeypatch):
    """Ten jobs that differ in values only: Hydra composes their groups once (the first), not ten times."""
    loader, master = loader_and_master
    calls = []
    original = cc._ORIGINAL
    monkeypatch.setattr(cc, "_ORIGINAL", lambda *a: calls.append(a[2]) or original(*a))
    cc._BASES.clear()
    for k in range(10):
        cfg = cc.load_sweep_config(loader, master, ["object=tri_prism", f"object.pose.yaw_deg={k}", "noise=paper"])
        assert cfg.object.pose.yaw_deg == k
    assert calls == [["object=tri_prism", "noise=paper"]]


def test_the_env_switch_leaves_hydras_composition(monkeypatch):
    from hydra._internal.config_loader_impl import ConfigLoaderImpl

    original = ConfigLoaderImpl.load_sweep_config
    monkeypatch.setattr(ConfigLoaderImpl, "load_sweep_config", cc._ORIGINAL)
    monkeypatch.setenv("SOFTGRASP_COMPOSE_CACHE", "0")
    cc.install()
    assert ConfigLoaderImpl.load_sweep_config is cc._ORIGINAL
    monkeypatch.delenv("SOFTGRASP_COMPOSE_CACHE")
    cc.install()
    assert ConfigLoaderImpl.load_sweep_config is cc.load_sweep_config
    monkeypatch.setattr(ConfigLoaderImpl, "load_sweep_config", original)


def test_the_outcome_flags_read_missing_values_as_false_without_pandas():
    """softgrasp.sweeps.outcome.flag (what a worker prints with, pandas not imported): None, NaN, pandas.NA
    and an array are not flags; numpy's and Python's booleans and numbers are."""
    import subprocess
    import sys

    import numpy as np
    import pandas as pd

    from softgrasp.sweeps.outcome import HELD, NOT_EXECUTED, SLIPPED, flag, grasp_outcome

    assert [flag(v) for v in (None, float("nan"), np.float32("nan"), pd.NA, np.array([True, True]))] == [False] * 5
    assert [flag(v) for v in (True, np.bool_(True), 1, 1.0, False, 0.0)] == [True] * 4 + [False] * 2
    assert grasp_outcome({"simulated": True, "success": np.bool_(True)}) == HELD
    assert grasp_outcome({"simulated": True, "success": pd.NA}) == SLIPPED
    assert grasp_outcome({"simulated": float("nan")}) == NOT_EXECUTED
    code = "import sys, softgrasp.__main__, softgrasp.pipeline, softgrasp.sweeps.outcome; print('pandas' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"
