"""RunRecorder: one file per run, and nothing left behind in a reused process (sweep workers)."""

from __future__ import annotations

import os

import numpy as np

from softgrasp.viz.recording import RunRecorder, read_entity_paths


def _threads() -> int:
    return len(os.listdir("/proc/self/task"))


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def _one_run(path, k: int) -> None:
    rec = RunRecorder(path, recording_id=f"leak-test-{k}")
    rec._log("capture/image", __import__("rerun").Image(np.full((480, 640, 3), k % 255, np.uint8)))
    rec.close()


def test_closed_recordings_free_their_threads_and_memory(tmp_path):
    """Before the orphan sweep in close(), each run left 2 threads and ~2.3 MB behind."""
    for k in range(3):  # warm-up: rerun's own process-wide threads and allocator pools
        _one_run(tmp_path / f"w{k}.rrd", k)
    threads, rss = _threads(), _rss_mb()
    for k in range(30):
        _one_run(tmp_path / f"run{k}.rrd", k)
    assert _threads() <= threads + 2
    assert _rss_mb() - rss < 30  # 30 runs leaked ~70 MB before
    paths, ids = read_entity_paths(tmp_path / "run29.rrd")
    assert ids == ["leak-test-29"] and "/capture/image" in paths


def test_every_file_carries_its_default_blueprint(tmp_path):
    """The blueprints go through a stream of our own (softgrasp.viz.recording._blueprint_storage):
    each run's file still holds its two (the layout it starts with, what an interrupted run keeps,
    and the framed one close() sends), not only the first file in the process."""
    from rerun.chunk import RrdReader

    for k in range(3):
        _one_run(tmp_path / f"run{k}.rrd", k)
    for k in range(3):
        reader = RrdReader(str(tmp_path / f"run{k}.rrd"))
        assert len(list(reader.blueprints())) == 2
        assert [r.recording_id for r in reader.recordings()] == [f"leak-test-{k}"]
