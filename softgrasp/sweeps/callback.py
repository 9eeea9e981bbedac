"""The end-of-sweep Hydra callback: one table of every run, and the sweep's exit status.

Registered in ``conf/config.yaml`` under ``hydra.callbacks``.  ``on_multirun_end``
receives no job results (with joblib or submitit they live in other processes), so
it reads the job folders back with :func:`softgrasp.sweeps.summary.collect` and
writes ``summary.parquet`` and ``summary.csv`` into the sweep folder.

``python -m softgrasp run --multirun ...`` ends non-zero only if every run failed:
the callback records the sweep's :class:`SweepOutcome` here and the CLI reads it
with :func:`last_outcome` after the Hydra app returns.  A grasp that slipped or collided
is not a failed run: the printed line counts the grasps of the ok runs apart
(``4 ok, 0 failed; grasps: 3 held, 1 slipped``) and names the jobs whose grasp failed.

In each job's process ``on_job_start``/``on_job_end`` write ``worker.json`` into the
job folder (host, pid, job id, start and end time), so the table says which worker
ran which job.

A sweep cut by Ctrl-C or SIGTERM (:mod:`softgrasp.sweeps.signals`) still writes its table and
line: the runs cut are ``interrupted`` (their result.json says so), the jobs never begun
``not_started``, and the CLI exits 130 / 143.  ``on_multirun_start`` records the sweep folder
for that and makes the local launchers stop cleanly (:mod:`softgrasp.sweeps.launcher`).
"""

from __future__ import annotations

import logging
import os
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback

__all__ = ["SummaryCallback", "SweepOutcome", "last_outcome", "reset", "summarise", "summarise_interrupted"]

log = logging.getLogger("softgrasp")
_MAX_LISTED = 5


@dataclass
class SweepOutcome:
    """How a sweep ended: the number of runs per status, and the summary's path (or why none)."""

    sweep_dir: str
    counts: dict[str, int] = field(default_factory=dict)
    grasps: dict[str, int] = field(default_factory=dict)  # the ok runs' grasps: held, slipped, ...
    summary: str | None = None
    error: str | None = None  # the summary could not be written

    @property
    def n_runs(self) -> int:
        return sum(self.counts.values())

    @property
    def n_ok(self) -> int:
        return self.counts.get("ok", 0)

    @property
    def all_failed(self) -> bool:
        """No run ended ok (failed, interrupted, killed or never started)."""
        return self.n_ok == 0


_OUTCOME: SweepOutcome | None = None


def last_outcome() -> SweepOutcome | None:
    """The outcome of the last sweep this process ran, or None (no multirun ended)."""
    return _OUTCOME


def reset() -> None:
    global _OUTCOME, _SWEEP_DIR
    _OUTCOME = _SWEEP_DIR = None


def _is_multirun() -> bool:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    try:
        return HydraConfig.get().mode == RunMode.MULTIRUN
    except ValueError:  # HydraConfig not set
        return False


class SummaryCallback(Callback):
    """Collect a multirun's job folders into summary.parquet / summary.csv at its end."""

    def __init__(self, worker_file: bool = True) -> None:
        self.worker_file = bool(worker_file)
        self._t0: float | None = None

    # ------------------------------------------------------------ in each job's process
    def on_job_start(self, config: Any, **kwargs: Any) -> None:
        self._t0 = time.time()

    def on_job_end(self, config: Any, job_return: Any, **kwargs: Any) -> None:
        if not self.worker_file or not _is_multirun():
            return
        from hydra.core.hydra_config import HydraConfig

        from softgrasp.io.atomic import write_json

        hc = HydraConfig.get()
        try:
            write_json(Path(hc.runtime.output_dir) / "worker.json", {
                "host": socket.gethostname(), "pid": os.getpid(), "job_id": str(hc.job.id),
                "start_unix_s": self._t0, "end_unix_s": time.time()})
        except OSError as e:  # metadata only: never fail a job for it
            log.warning("could not write worker.json: %s", e)

    # ------------------------------------------------------------ in the launching process
    def on_multirun_start(self, config: Any, **kwargs: Any) -> None:
        global _SWEEP_DIR
        from softgrasp.sweeps.launcher import make_interruptible

        from softgrasp.sweeps import compose_cache

        _SWEEP_DIR = _sweep_dir(config)
        compose_cache.install()  # the batch check composes each choice of config groups once (sweeps/compose_cache.py)
        make_interruptible(config)  # Ctrl-C / SIGTERM then stop a local sweep cleanly (sweeps/launcher.py)

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        summarise(_sweep_dir(config))


def _sweep_dir(config: Any) -> Path:
    sweep_dir = Path(str(config.hydra.sweep.dir))
    return sweep_dir if sweep_dir.is_absolute() else Path.cwd() / sweep_dir


_SWEEP_DIR: Path | None = None  # the sweep this process launches (on_multirun_start)


def summarise_interrupted(e: BaseException) -> None:
    """The summary of a sweep a signal cut in the launching process (the basic launcher runs its jobs
    there; a second Ctrl-C stops the cores launcher's wait): what ran, what was cut, what never began."""
    from softgrasp.sweeps import signals

    if _SWEEP_DIR is None:  # a single run, or a sweep stopped before its first job
        return
    print(f"softgrasp: the sweep was {signals.reason(e)}", file=sys.stderr)
    summarise(_SWEEP_DIR)


def _job_name(r) -> str:
    if isinstance(r["job"], str):
        return f"job {r['job']}"
    return "a job" if r.get("job_num") is None or r["job_num"] != r["job_num"] else f"job #{int(r['job_num'])}"


def summarise(sweep_dir: Path) -> SweepOutcome:
    """Write the sweep's summary.parquet / summary.csv and print its line: runs per status, the grasps
    of the ok runs, and the jobs that did not end ok (failed, interrupted, not started ...)."""
    global _OUTCOME
    from softgrasp.errors import SoftgraspError
    from softgrasp.sweeps.summary import HELD, NOT_EXECUTED, OK, collect, grasp_counts, row_outcomes, \
        status_counts, write_summary

    try:
        df = collect(sweep_dir)
        pq, _ = write_summary(sweep_dir, df)
    except (SoftgraspError, OSError, ValueError) as e:
        _OUTCOME = SweepOutcome(str(sweep_dir), error=str(e))
        print(f"softgrasp: error: cannot write the sweep's summary: {e}", file=sys.stderr)
        return _OUTCOME
    for problem in df.attrs.get("problems", []):
        print(f"softgrasp: warning: {problem}", file=sys.stderr)
    _OUTCOME = out = SweepOutcome(str(sweep_dir), status_counts(df), grasp_counts(df), summary=str(pq))
    bad = df[df["status"] != OK]
    # failed runs, then each other status by name: an interrupted or unstarted run is not a failed one
    other = "".join(f", {n} {s.replace('_', ' ')}" for s, n in out.counts.items() if s not in (OK, "failed"))
    grasps = f"; grasps: {', '.join(f'{n} {k}' for k, n in out.grasps.items())}" if out.grasps else ""
    print(f"softgrasp: sweep of {out.n_runs} runs: {out.n_ok} ok, {out.counts.get('failed', 0)} failed{other}"
          f"{grasps}; table: {pq} (and summary.csv)")
    for _, r in bad.head(_MAX_LISTED).iterrows():
        err = r["error"] if isinstance(r["error"], str) else ""
        first = err.strip().splitlines()[0] if err.strip() else ""
        print(f"softgrasp:   {_job_name(r)}: {r['status']}: {first}")
    if len(bad) > _MAX_LISTED:
        print(f"softgrasp:   ... and {len(bad) - _MAX_LISTED} more (see the table's status and error columns)")
    ok = df[df["status"] == OK]
    dropped = [(r["job"], kind, r.get("execute.reason")) for (_, r), kind in zip(ok.iterrows(), row_outcomes(ok))
               if kind not in (HELD, NOT_EXECUTED)]
    for job, kind, reason in dropped[:_MAX_LISTED]:
        print(f"softgrasp:   job {job}: ok, the grasp {kind}" + (f": {reason}" if isinstance(reason, str) else ""))
    if len(dropped) > _MAX_LISTED:
        print(f"softgrasp:   ... and {len(dropped) - _MAX_LISTED} more grasps not held "
              "(see the table's execute.success and execute.reason columns)")
    cut = out.counts.get("interrupted", 0) + out.counts.get("not_started", 0)
    if out.all_failed and not cut:  # a sweep stopped by a signal has failed nothing: its exit code says why
        print(f"softgrasp: error: every run of the sweep failed ({len(bad)} of {out.n_runs})", file=sys.stderr)
    return out
