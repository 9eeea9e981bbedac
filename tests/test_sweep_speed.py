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


# ------------------------------------------------------------------ the launching process's batch check
def _sweeper(loader, master):
    """What ``validate_batch_is_legal`` reads of a sweeper (the basic sweeper's fields)."""
    from types import SimpleNamespace

    return SimpleNamespace(hydra_context=SimpleNamespace(config_loader=loader), config=master)


def _verdict(check, sweeper, batch):
    try:
        check(sweeper, batch)
    except ConfigCompositionException as e:
        return str(e)
    return "ok"


BATCHES = [
    [["k2=0.001", "seed=1"], ["k2=0.01", "seed=1"], ["k2=0.001", "seed=2"], ["object=frustum", "k2=0.5"]],
    JOBS,  # adds, deletes, keys twice and inside others: each as Hydra checks it
    [["k2=0.1"], ["k2=abc"], ["k2=0.2"]],  # a bad value after good ones of the same key
    [["object=tri_prism", "n=12"], ["object=tri_prism", "n=[1,2]"]],
    [["+extra=1", "k2=0.1"], ["+extra=2", "k2=0.2"]],  # two jobs' adds of one key: legal, each job on its own
    [["+extra={a: 1}"], ["extra.a=2"]],  # only the first job adds the key the second sets
    [["object=tri_prism", "k2=0.1"], ["object=tri_prism", "object.nosuch=5"]],  # a key the group does not have
    [["nosuchkey=1", "k2=0.1"]],
]


@pytest.mark.parametrize("batch", BATCHES, ids=lambda b: "; ".join(" ".join(j) for j in b)[:60])
def test_the_batch_check_gives_hydras_verdict(batch, loader_and_master, monkeypatch):
    """The same verdict, and the same message, as Hydra's check composing every job."""
    loader, master = loader_and_master
    sweeper = _sweeper(loader, master)
    monkeypatch.setattr(type(loader), "load_sweep_config", cc._ORIGINAL)
    want = _verdict(cc._ORIGINAL_VALIDATE, sweeper, batch)
    monkeypatch.setattr(type(loader), "load_sweep_config", cc.load_sweep_config)
    cc._BASES.clear()
    assert _verdict(cc.validate_batch_is_legal, sweeper, batch) == want


def test_the_batch_check_applies_each_line_once(loader_and_master, monkeypatch):
    """60 jobs (3 values × 20 seeds) on two choices of groups: two compositions, and the 23 distinct lines
    applied once per choice, in place of 60 compositions."""
    from hydra._internal.config_loader_impl import ConfigLoaderImpl

    loader, master = loader_and_master
    composed, applied = [], []
    original, apply = cc._ORIGINAL, ConfigLoaderImpl._apply_overrides_to_config
    monkeypatch.setattr(cc, "_ORIGINAL", lambda *a: composed.append(a[2]) or original(*a))
    monkeypatch.setattr(ConfigLoaderImpl, "_apply_overrides_to_config",
                        staticmethod(lambda ovs, cfg: applied.extend(o.input_line for o in ovs) or apply(ovs, cfg)))
    monkeypatch.setattr(type(loader), "load_sweep_config", cc.load_sweep_config)
    cc._BASES.clear()
    batch = [[f"noise={nz}", f"k2={k2}", f"seed={s}"] for nz in ("none", "paper") for k2 in (0.001, 0.01, 0.1)
             for s in range(10)]
    cc.validate_batch_is_legal(_sweeper(loader, master), batch)
    assert sorted(composed) == [["noise=none"], ["noise=paper"]]
    applied = [line for line in applied if not line.startswith("hydra.")]  # Hydra's own, in each composition
    assert len(applied) == 2 * (3 + 10) and len(set(applied)) == 13


def test_a_workers_shared_job_arguments_are_unpickled_once_a_sweep(monkeypatch):
    import pickle

    from softgrasp.sweeps import launcher

    loads, original = [], pickle.loads
    monkeypatch.setattr(launcher.pickle, "loads", lambda b: loads.append(b) or original(b))
    launcher._SHARED.clear()
    a, b = pickle.dumps(("ctx", "cfg", "task", "state")), pickle.dumps(("ctx2", "cfg2", "task2", "state2"))
    for _ in range(3):
        assert launcher._shared_args("sweep-1", a) == ("ctx", "cfg", "task", "state")
    assert launcher._shared_args("sweep-2", b)[0] == "ctx2"  # a reused worker, the next sweep
    assert len(loads) == 2 and list(launcher._SHARED) == ["sweep-2"]
