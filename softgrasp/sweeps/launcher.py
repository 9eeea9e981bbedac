"""Local sweeps stopped cleanly by Ctrl-C or SIGTERM: the joblib launcher (``hydra/launcher=cores`` or
``joblib``) and submitit's local one (``slurm_local``).

The plugin's own launch, on a signal, lets joblib kill its loky workers with SIGKILL while
they are writing result.json (the cut jobs were left "missing"), and prints joblib's traceback
and the leaked-semaphore warnings of the killed workers.  :func:`launch` differs only in that:

- each worker handles SIGINT / SIGTERM (:mod:`softgrasp.sweeps.signals`, from loky's initializer):
  the run it is doing ends ``interrupted`` with result.json and run.rrd written, and returns;
- the parent, at the first signal, raises nothing: it writes the stop marker into the sweep
  folder and passes the signal on to its workers (a ``kill`` of the parent alone reaches
  them too); a job not yet begun is then skipped without a folder (``not_started`` in the
  summary), so the sweep ends in seconds, through the summary callback as usual;
- a second signal stops waiting (joblib then kills the workers, as before).

Hydra instantiates launchers only from the ``hydra_plugins`` package, so this is not a launcher
class of its own: the summary callback's ``on_multirun_start`` (in the launching process, before
any job) puts :func:`launch` in place of the plugin's ``_core.launch``, which the plugin's
``JoblibLauncher.launch`` looks up at each call, and wraps submitit's local launch (:func:`make_interruptible`).
"""

from __future__ import annotations

import logging
import os
import pickle
import signal
import threading
import uuid
from pathlib import Path
from typing import Any, Sequence

from hydra.core.singleton import Singleton
from hydra.core.utils import JobReturn, JobStatus, configure_log, filter_overrides, setup_globals
from hydra_plugins.hydra_joblib_launcher import _core

from softgrasp.sweeps import compose_cache, signals

__all__ = ["launch", "make_interruptible", "NOT_RUN"]

log = logging.getLogger(__name__)
NOT_RUN = {"status": "not_started"}  # a skipped job's return value (it has no folder)


def _init_worker() -> None:
    signals.install("worker")


#: the sweeps (tokens) whose Hydra state this worker process has set: set once a sweep, not once a job
_STATE_OF: set[str] = set()


#: the sweep's shared job arguments, unpickled once a sweep in this worker: token -> (hydra_context, config,
#: task_function, singleton_state)
_SHARED: dict[str, tuple] = {}


def _execute_job(token: str, sweep_dir: str, idx: int, overrides: Sequence[str], shared: bytes) -> JobReturn:
    """In a worker: the plugin's execute_job, unless the sweep was asked to stop.

    ``shared`` holds the arguments every job of the sweep gets alike (Hydra's context, the master config, the
    task function, Hydra's global state: 172 kB), pickled once by the launching process; this worker
    unpickles them at its first job of the sweep (~15 ms a job before, and ~20 ms of the launching
    process's time to pickle them for each).
    The plugin sets the launching process's Hydra state at every job, and with it Hydra re-scans every
    installed plugin (~20 ms a job); the state is the same for every job of a sweep, so this worker sets it
    at its first job of the sweep and its later jobs run on it, as the jobs of the basic launcher all run
    in one process."""
    signals.begin_sweep_job(token)
    compose_cache.install()  # this worker composes each choice of config groups once (sweeps/compose_cache.py)
    if signals.stop_requested(sweep_dir):
        return JobReturn(overrides=list(overrides), status=JobStatus.COMPLETED, _return_value=dict(NOT_RUN))
    hydra_context, config, task_function, singleton_state = _shared_args(token, shared)
    if token in _STATE_OF:
        return _lean(_execute_job_on_state(idx, overrides, hydra_context, config, task_function))
    _STATE_OF.clear()  # a reused worker: an earlier sweep's state is not this one's
    out = _core.execute_job(idx, overrides, hydra_context, config, task_function, singleton_state)
    _STATE_OF.add(token)
    return _lean(out)


def _shared_args(token: str, shared: bytes) -> tuple:
    """The sweep ``token``'s shared job arguments, unpickled at this worker's first job of it."""
    args = _SHARED.get(token)
    if args is None:
        _SHARED.clear()  # a reused worker: an earlier sweep's arguments are not this one's
        args = _SHARED[token] = pickle.loads(shared)
    return args


def _lean(ret: JobReturn) -> JobReturn:
    """The job's return without its two configs: the launching process reads only each job's status and
    return value (Hydra's sweeper; the summary reads the job folders), and pickling the configs back
    (~70 kB, its schema classes by value) cost the worker ~7 ms a job and the launching process ~4."""
    ret.cfg = None
    ret.hydra_cfg = None
    return ret


def _execute_job_on_state(idx: int, overrides: Sequence[str], hydra_context: Any, config: Any,
                          task_function: Any) -> JobReturn:
    """``_core.execute_job`` without its ``Singleton.set_state`` (this worker holds the sweep's state) and its
    ``HydraConfig.set_config`` (``run_job`` sets the job's config first thing, twice: each a deep copy of
    Hydra's own config, ~8 ms)."""
    from hydra.core.utils import run_job
    from omegaconf import open_dict

    setup_globals()
    sweep_config = hydra_context.config_loader.load_sweep_config(config, list(overrides))
    with open_dict(sweep_config):
        sweep_config.hydra.job.id = "{}_{}".format(sweep_config.hydra.job.name, idx)
        sweep_config.hydra.job.num = idx
    return run_job(hydra_context=hydra_context, config=sweep_config, task_function=task_function,
                   job_dir_key="hydra.sweep.dir", job_subdir_key="hydra.sweep.subdir")


def _forward(signum: int) -> None:
    """Pass a stop signal on to this process's children (the loky workers), which handle it."""
    try:
        import psutil
    except ImportError:  # pragma: no cover - psutil is joblib's optional dependency
        return
    for child in psutil.Process(os.getpid()).children():
        try:
            child.send_signal(signum)
        except psutil.Error:  # gone already
            pass


def launch(launcher: Any, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
    """The plugin's ``_core.launch``, stopped cleanly by a signal (see the module docstring)."""
    setup_globals()
    assert launcher.config is not None and launcher.task_function is not None and launcher.hydra_context is not None
    configure_log(launcher.config.hydra.hydra_logging, launcher.config.hydra.verbose)
    sweep_dir = Path(str(launcher.config.hydra.sweep.dir))
    sweep_dir.mkdir(parents=True, exist_ok=True)
    token = getattr(launcher, "_softgrasp_token", None)
    if token is None:  # this sweep, for workers reused from an earlier one
        token = launcher._softgrasp_token = uuid.uuid4().hex
        signals.clear_marker(sweep_dir)  # a new sweep into an old folder: its stop is not ours
    cfg = dict(launcher.joblib)
    cfg["backend"] = "loky"  # as the plugin: threads are incompatible with Hydra
    _core.process_joblib_cfg(cfg)
    log.info("Joblib.Parallel({}) is launching {} jobs".format(",".join(f"{k}={v}" for k, v in cfg.items()),
                                                               len(job_overrides)))
    log.info(f"Launching jobs, sweep output dir : {sweep_dir}")
    for idx, overrides in enumerate(job_overrides):
        log.info("\t#{} : {}".format(idx, " ".join(filter_overrides(overrides))))
    from joblib import Parallel, delayed

    import cloudpickle  # joblib's loky pickles each job's arguments with it: the same, once

    shared = cloudpickle.dumps((launcher.hydra_context, launcher.config, launcher.task_function,
                                Singleton.get_state()))
    with signals.waiting_for_workers(sweep_dir, forward=_forward):
        runs = Parallel(**cfg, initializer=_init_worker)(
            delayed(_execute_job)(token, str(sweep_dir), initial_job_idx + idx, overrides, shared)
            for idx, overrides in enumerate(job_overrides))
    assert all(isinstance(r, JobReturn) for r in runs)
    return runs


_controllers: list = []  # the submitit controllers this process started (their Popen objects)


def _job_processes(tasks: bool = True) -> list:
    """The live processes of the submitit jobs this process started: each controller and, with
    ``tasks``, its descendants (the job's task)."""
    import psutil

    out = []
    for c in _controllers:
        if c.poll() is not None:
            continue
        try:
            proc = psutil.Process(c.pid)
            out += [proc, *(proc.children(recursive=True) if tasks else [])]
        except psutil.Error:  # gone already
            pass
    return out


def _signal_all(procs, signum: int) -> None:
    import psutil

    for p in procs:
        try:
            p.send_signal(signum)
        except psutil.Error:  # gone already
            pass


def _forward_submitit(signum: int) -> None:
    """The first signal, passed on to the submitit jobs.  SIGINT to all their processes: the
    controllers ignore it, each task records its cut run (a ``kill -INT`` of the launcher alone
    reaches them as a terminal's Ctrl-C does).  Another signal as SIGTERM to the controllers,
    which pass it on to their tasks."""
    if signum == signal.SIGINT:
        _signal_all(_job_processes(), signal.SIGINT)
    else:
        _signal_all(_job_processes(tasks=False), signal.SIGTERM)


def _start_controller_deaf_to_sigint(original):
    """submitit's ``start_controller`` (one process a job, which starts the job's task and waits for
    it), the controller started with SIGINT ignored and blocked; both pass through exec to it and its
    task.  A terminal's Ctrl-C reaches the whole process group: the controller, at its default
    handler, died of a KeyboardInterrupt (its traceback on the terminal, one a job) and killed its task
    a second later (SIGKILL: a run cut in result.json's writing; no result for the launcher, then
    submitit's UncompletedJobError).  Now only the task acts on it: :func:`softgrasp.sweeps.signals.install`
    gives it softgrasp's handlers and unblocks SIGINT, so a Ctrl-C that came while the task was
    starting is delivered then and cuts the run at its first stage.  The parent blocks SIGINT while it
    starts a controller (the handler it has back after, the signal is delivered then, not lost)."""
    def start(*args, **kwargs):
        if threading.current_thread() is not threading.main_thread():
            return original(*args, **kwargs)
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            proc = original(*args, **kwargs)
        finally:
            signal.signal(signal.SIGINT, handler)
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        _controllers.append(proc)
        return proc

    start._softgrasp = True
    return start


def _submitit_local_launch(original):
    """submitit's LocalLauncher.launch, waiting through the first signal as :func:`launch` does.

    Its jobs are processes of their own, each a task under a submitit controller started deaf to
    SIGINT (:func:`_start_controller_deaf_to_sigint`).  At the first signal the parent writes the
    stop marker and passes the signal on (:func:`_forward_submitit`); the tasks record their cut
    runs (the handlers of :func:`softgrasp.__main__._task`) and return, and the sweep ends through
    the summary callback with the one-line stop message.  A second signal stops the wait and kills
    every process of the jobs (SIGINT no longer would: they ignore it).
    """
    def launch_(self, job_overrides, initial_job_idx):
        with signals.waiting_for_workers(Path(str(self.config.hydra.sweep.dir)), forward=_forward_submitit):
            try:
                return original(self, job_overrides, initial_job_idx)
            except BaseException:  # the second signal, or the launcher's own failure: leave no job running
                _signal_all(_job_processes(), signal.SIGKILL)
                raise
            finally:
                _controllers.clear()

    launch_._softgrasp = True
    return launch_


def make_interruptible(config: Any) -> bool:
    """Make the launcher of ``config`` stop cleanly on a signal: the joblib plugin's launches with
    :func:`launch`, submitit's local one waits through the first signal; True if either applies.
    (The SLURM launcher's jobs run on the cluster: a Ctrl-C of the login node's process stays Hydra's.)"""
    target = str(((config.get("hydra") or {}).get("launcher") or {}).get("_target_", ""))
    if target.startswith("hydra_plugins.hydra_joblib_launcher."):
        _core.launch = launch
        return True
    if target == "hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher":
        from hydra_plugins.hydra_submitit_launcher.submitit_launcher import LocalLauncher

        from submitit.local import local as submitit_local

        if not getattr(LocalLauncher.launch, "_softgrasp", False):
            LocalLauncher.launch = _submitit_local_launch(LocalLauncher.launch)
        if not getattr(submitit_local.start_controller, "_softgrasp", False):
            submitit_local.start_controller = _start_controller_deaf_to_sigint(submitit_local.start_controller)
        return True
    return False
