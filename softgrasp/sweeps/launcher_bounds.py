"""Bounds of the launchers' numeric keys (``hydra.launcher.*``), checked before a sweep starts.

The joblib and submitit plugins' schemas check only the keys' types.  Past these bounds a sweep
ended in the launcher's traceback with no table (``n_jobs=0``, ``batch_size=0``, ``timeout=1e-9``;
submitit's ``tasks_per_node=0``, ``nodes=2``, ``timeout_min=0``), started a process per unit
(``n_jobs=1e9``: loky starts every worker up front) or ran each run several times into one folder
(``tasks_per_node=2``); found by scripts/fuzz_sweeps.py.  :func:`check_launcher` is called by the
CLI's precheck (``softgrasp.__main__._precheck``) on the composed Hydra config of a multirun, and
raises a ConfigError naming the key: one line, exit 2, before any job.
"""

from __future__ import annotations

import math
import shutil
import os
from typing import Any

from softgrasp.errors import ConfigError

__all__ = ["check_launcher", "N_JOBS_MAX", "JOBLIB_TIMEOUT_MIN_S"]

_JOBLIB = "hydra_plugins.hydra_joblib_launcher."
_SUBMITIT = "hydra_plugins.hydra_submitit_launcher.submitit_launcher."
_CORES = os.cpu_count() or 1
#: joblib workers: loky starts every one up front, each a Python process of ~0.3 GB, and a run is
#: single-threaded, so workers past the cores only share them (n_jobs=1e9 asked for 1e9 processes)
N_JOBS_MAX = 4 * _CORES
#: joblib's per-task timeout: a run past it aborts the whole sweep (TimeoutError; the runs then
#: going lose their result.json and the sweep its table); a run is kept under a minute by its own
#: limits (README "Limits"), so a timeout must not be below that
JOBLIB_TIMEOUT_MIN_S = 60.0


def _int(launcher: Any, key: str, lo: int | None = None, hi: int | None = None, why: str = "",
         optional: bool = False, extra: str = "") -> int | None:
    v = launcher.get(key)
    if v is None and optional:
        return None
    if isinstance(v, str) and v.strip().lstrip("+-").isdigit():
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int):
        raise ConfigError(f"hydra.launcher.{key}", f"must be {extra}an integer{' or null' if optional else ''}, "
                                                   f"got {v!r}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        rng = f"{lo}" if lo == hi else f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ConfigError(f"hydra.launcher.{key}", f"must be {rng}, got {v}" + (f" ({why})" if why else ""))
    return v


def _float(launcher, key: str, unit: str) -> float | None:
    """launcher[key] as a float, None when null; a value that is no number is refused, naming the key."""
    v = launcher.get(key)
    if v is None:
        return None
    try:
        return float(v)
    except (TypeError, ValueError):
        raise ConfigError(f"hydra.launcher.{key}", f"must be null or a number of {unit}, got {v!r}") from None


def check_cluster(launcher: Any) -> None:
    """ConfigError when the launcher submits to SLURM and this machine has no ``srun``: submitit looks
    for it only once the sweep has started, and ended it in a 25-line traceback (and a sweep folder
    holding only multirun.yaml)."""
    target = str((launcher or {}).get("_target_") or "")
    if target.startswith(_SUBMITIT) and target.endswith("SlurmLauncher") and shutil.which("srun") is None:
        raise ConfigError("hydra/launcher", "slurm submits to a SLURM cluster, and there is no srun on the PATH "
                                            "(not a SLURM login node?): run the sweep from one, or use "
                                            "hydra/launcher=slurm_local (the same jobs as local processes) or "
                                            "hydra/launcher=cores")


def check_launcher(launcher: Any) -> None:
    """Bounds of the numeric keys of the joblib and submitit launchers (``hydra.launcher.*``), checked
    before a sweep starts; raise ConfigError naming the key.  The plugins' schemas check only types:
    past these bounds a sweep ended in a launcher's traceback with no table (n_jobs=0,
    batch_size=0, timeout=1e-9, tasks_per_node=0, nodes=2, timeout_min=0), ran every run twice
    (tasks_per_node=2) or started a process per unit (n_jobs=1e9)."""
    if launcher is None:
        return
    target = str(launcher.get("_target_") or "")
    if target.startswith(_JOBLIB):
        n = _int(launcher, "n_jobs", optional=True)
        if n is not None and (n == 0 or n < -_CORES or n > N_JOBS_MAX):
            raise ConfigError("hydra.launcher.n_jobs", f"must be 1 to {N_JOBS_MAX} workers, or -1 to -{_CORES} "
                                                       f"(-k: all {_CORES} cores but k-1), got {n} (loky starts every "
                                                       "worker up front, ~0.3 GB each, and a run is single-threaded: "
                                                       "workers past the cores only share them)")
        bs = launcher.get("batch_size")
        if not (isinstance(bs, str) and bs == "auto"):
            _int(launcher, "batch_size", 1, why="the runs handed to a worker at a time", extra="'auto' or ")
        _int(launcher, "verbose", optional=True)
        t = launcher.get("timeout")
        tf = _float(launcher, "timeout", "seconds")
        if tf is not None:
            if not (math.isfinite(tf) and tf >= JOBLIB_TIMEOUT_MIN_S):
                raise ConfigError("hydra.launcher.timeout", f"must be null or a finite number >= "
                                                            f"{JOBLIB_TIMEOUT_MIN_S:g} s, got {t!r} (a run past "
                                                            "joblib's timeout aborts the whole sweep: the runs going "
                                                            "lose their result.json, the sweep its table)")
    elif target.startswith(_SUBMITIT):
        _int(launcher, "timeout_min", 1, why="submitit kills a run after timeout_min minutes")
        one = "a run is one process: submitit would start that many copies of each run, into one folder"
        _int(launcher, "tasks_per_node", 1, 1, why=one)
        _int(launcher, "nodes", 1, 1, why=one)
        _int(launcher, "cpus_per_task", 1, optional=True, why="a run needs a CPU")
        _int(launcher, "gpus_per_node", 0, optional=True)
        mem = launcher.get("mem_gb")
        mf = _float(launcher, "mem_gb", "GB")
        if mf is not None:
            if not (math.isfinite(mf) and mf > 0):
                raise ConfigError("hydra.launcher.mem_gb", f"must be null or > 0 GB, got {mem!r}")
        if "array_parallelism" in launcher:
            _int(launcher, "array_parallelism", 1, why="runs of the array at once")
        if "max_num_timeout" in launcher:
            _int(launcher, "max_num_timeout", 0)
