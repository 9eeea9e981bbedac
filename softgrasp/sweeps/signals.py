"""Stopping a run or a sweep on SIGINT (Ctrl-C) and SIGTERM (``timeout``, ``kill``, a cluster's pre-emption).

A signal becomes an exception only where the pipeline can record it: inside
:func:`catching` (the stages of :func:`softgrasp.pipeline.run_pipeline`), so result.json then says
``interrupted`` and run.rrd is closed.  Elsewhere a signal is kept as *pending* and acted on later;
what "later" means depends on the process's role:

``main``    the process the user started (``python -m softgrasp run``), running its jobs itself
            (a single run, the basic launcher): outside a run a signal raises at once; inside a
            run but outside :func:`catching` (writing result.json) it raises when the run returns.
``parent``  the launching process while :class:`~softgrasp.sweeps.launcher.InterruptibleJoblibLauncher`
            waits for its workers: the first signal raises nothing, so joblib does not kill the
            workers while they write their result.json; it writes a stop marker into the sweep
            folder and every job not yet begun is skipped (no folder: ``not_started`` in the
            summary); a second signal raises (kill everything now).
``worker``  a job process (a loky worker, a submitit task): a signal between runs only marks the
            worker stopped; the job cut returns normally, so the launcher gets every result.

SIGINT raises :class:`KeyboardInterrupt`, SIGTERM :class:`Terminated` (a KeyboardInterrupt, so every
``except KeyboardInterrupt`` treats both alike).  Exit codes are the shell's: 128 + the signal.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from pathlib import Path

__all__ = ["Terminated", "install", "restore", "installed", "catching", "in_run", "pending", "seen", "raise_pending", "exit_code",
           "interruption", "reason", "waiting_for_workers", "begin_sweep_job", "stop_requested", "clear_marker",
           "STOP_MARKER"]

STOP_MARKER = ".interrupted"  # in the sweep folder: the sweep was asked to stop (its text: the signal's name)


class Terminated(KeyboardInterrupt):
    """SIGTERM (or another stop signal than SIGINT) arrived: ``timeout``, ``kill``, a scheduler's pre-emption."""

    def __init__(self, signum: int = signal.SIGTERM):
        self.signum = int(signum)
        super().__init__(f"stopped by {signal.Signals(self.signum).name}")

    def __reduce__(self):  # pickled by its signal (a worker's exception travels to the launcher)
        return type(self), (self.signum,)


_role = "worker"
_catching = False  # inside catching(): a signal raises
_raised = False  # the signal of this catching() region was raised: later ones wait for the run to end
_in_run = 0
_pending: int | None = None  # a signal not yet acted on
_seen: int | None = None  # the first signal since install() or a new sweep (the exit code; a worker's stop)
_count = 0  # signals since then (the parent stops waiting at the second)
_sweep_dir: Path | None = None  # parent: where the stop marker goes
_forward = None  # parent: passes a signal on to the workers
_token: str | None = None  # worker: the sweep of its last job


def interruption(signum: int) -> KeyboardInterrupt:
    """The exception a signal becomes."""
    return KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)


def exit_code(e: BaseException | int | None) -> int:
    """128 + the signal (130 for Ctrl-C, 143 for SIGTERM), as a shell reports a process it stopped."""
    if isinstance(e, int):
        return 128 + e
    return 128 + (e.signum if isinstance(e, Terminated) else signal.SIGINT)


def reason(e: BaseException) -> str:
    """What result.json's error message says of an interruption."""
    if isinstance(e, Terminated):
        return f"stopped by {signal.Signals(e.signum).name} (a timeout, a kill, a cluster's pre-emption)"
    return "interrupted by the user"


def _handler(signum, frame):  # noqa: ARG001 - the signal module's signature
    global _pending, _seen, _count, _raised
    _count += 1
    if _seen is None:
        _seen = signum
    if _catching:
        if not _raised:
            _raised = True
            raise interruption(signum)
        return  # the run is being cut already: let it record that
    if _role == "parent":
        if _count == 1:
            _write_marker(signum)
            if _forward is not None:
                _forward(signum)
            # os.write, not print: a print here could re-enter a write of the main thread's stderr
            os.write(2, f"softgrasp: {signal.Signals(signum).name}: stopping the sweep: the runs under way "
                        "record that they were cut, the others are skipped (a second signal kills them)\n"
                        .encode())
            return
        raise interruption(signum)  # a second signal: stop waiting
    if _role == "main" and not _in_run:
        raise interruption(signum)
    if _pending is None:
        _pending = signum


def _write_marker(signum: int) -> None:
    if _sweep_dir is None:
        return
    try:
        (_sweep_dir / STOP_MARKER).write_text(signal.Signals(signum).name + "\n", encoding="utf-8")
    except OSError:  # the jobs then run on; the stop must not fail itself
        pass


def _reset() -> None:
    global _pending, _seen, _count, _raised
    _pending, _seen, _count, _raised = None, None, 0, False


def install(role: str) -> dict:
    """Handle SIGINT and SIGTERM in this process as ``role`` does (see the module docstring);
    returns the handlers it replaced (for :func:`restore`).

    Only the main thread can set handlers: elsewhere (a thread of a test) nothing changes.  The two
    signals are unblocked: one that arrived while they were blocked is handled as it returns.
    """
    global _role
    if threading.current_thread() is not threading.main_thread():
        return {}
    _role = role
    _reset()
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    for s in before:
        signal.signal(s, _handler)
    # a process may start with them blocked (a submitit task: launcher._start_controller_deaf_to_sigint):
    # one that came while it started is delivered now, to the handler
    signal.pthread_sigmask(signal.SIG_UNBLOCK, set(before))
    return before


def restore(before: dict) -> None:
    """Put back the handlers :func:`install` replaced."""
    global _role
    for s, h in before.items():
        signal.signal(s, h if h is not None else signal.SIG_DFL)
    if before:
        _role = "worker"


def installed() -> bool:
    return signal.getsignal(signal.SIGTERM) is _handler


def role() -> str:
    return _role


@contextlib.contextmanager
def waiting_for_workers(sweep_dir: str | Path, forward=None):
    """The parent's role while a launcher waits for its workers (restored after); ``forward(signum)``
    passes the first signal on to them."""
    global _role, _sweep_dir, _count, _forward
    old, _role, _sweep_dir, _count, _forward = _role, "parent", Path(sweep_dir), 0, forward
    try:
        yield
    finally:
        _role, _sweep_dir, _forward = old, None, None


def pending() -> int | None:
    """The signal that arrived and has not been acted on, or None."""
    return _pending


def seen() -> int | None:
    """The first signal since :func:`install` (the process's exit code), or None."""
    return _seen


def raise_pending() -> None:
    """Raise a signal that arrived while it could not be raised (the run's set-up, result.json's writing)."""
    global _pending
    if _pending is not None:
        s, _pending = _pending, None
        raise interruption(s)


@contextlib.contextmanager
def in_run():
    """A run: a signal here never raises outside :func:`catching` (result.json is being written)."""
    global _in_run
    _in_run += 1
    try:
        yield
    finally:
        _in_run -= 1


@contextlib.contextmanager
def catching():
    """Where a signal raises at once: the stages.  A signal that came before is raised on entry."""
    global _catching, _raised
    raise_pending()
    _catching, _raised = True, False
    try:
        yield
    finally:
        _catching = False


def begin_sweep_job(token: str) -> None:
    """A worker is handed a job of sweep ``token``: a stop seen in an earlier sweep no longer counts."""
    global _token
    if token != _token:
        _token = token
        _reset()


def stop_requested(sweep_dir: str | Path | None) -> bool:
    """This worker was signalled in this sweep, or the sweep's parent wrote the stop marker: begin no new job."""
    if _seen is not None:
        return True
    return sweep_dir is not None and (Path(sweep_dir) / STOP_MARKER).exists()


def clear_marker(sweep_dir: str | Path) -> None:
    """A new sweep into the folder: an old stop marker must not stop it."""
    with contextlib.suppress(FileNotFoundError):
        os.remove(Path(sweep_dir) / STOP_MARKER)
