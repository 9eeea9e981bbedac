"""python -m softgrasp view <run folder or .rrd> [--port 9090] [--grpc-port 9877] [--print-url]

Serves a recording in rerun's web viewer on 127.0.0.1 only (rerun binds every interface unless
told otherwise), for a machine without a display: open the printed address in a browser on the same
machine, or forward the two ports over ssh:

    ssh -L 9090:127.0.0.1:9090 -L 9877:127.0.0.1:9877 <host>

The viewer is the one of the rerun-sdk softgrasp pins (its `rerun` command), so the recording opens
in the release that wrote it.  Ctrl-C stops it.

A run folder stands for its run.rrd (a sweep's folder for its report.rrd, the reproduce folder for
reproduce.rrd).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path
from urllib.parse import quote

__all__ = ["main", "recording_path", "viewer_command", "viewer_url"]

_NAMES = ("run.rrd", "report.rrd", "reproduce.rrd")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line on stderr, exit 2
        print(f"softgrasp view: error: {message} (python -m softgrasp view --help)", file=sys.stderr)
        raise SystemExit(2)


def recording_path(target: Path) -> Path:
    """The .rrd a user named: the file itself, or the recording in a run/sweep/reproduce folder.

    Raises FileNotFoundError with a one-line reason naming what was looked for."""
    target = Path(target)
    if target.is_file():
        if target.suffix != ".rrd":
            raise FileNotFoundError(f"{target} is not a rerun recording (.rrd)")
        return target
    if target.is_dir():
        for name in _NAMES:
            if (target / name).is_file():
                return target / name
        raise FileNotFoundError(f"{target} holds no recording ({', '.join(_NAMES)})")
    raise FileNotFoundError(f"{target}: no such file or folder")


def viewer_url(port: int, grpc_port: int) -> str:
    """The web viewer's address, pointing it at the gRPC server on 127.0.0.1 (not ``localhost``,
    which a browser may resolve to ::1, where nothing listens)."""
    return f"http://127.0.0.1:{port}/?url=" + quote(f"rerun+http://127.0.0.1:{grpc_port}/proxy", safe="")


def _viewer_binary() -> str:
    """The viewer that came with the pinned rerun-sdk: rerun_cli's binary itself (the ``rerun`` on PATH
    is a wrapper that runs it as a child, which outlives the wrapper when that is killed), else PATH's."""
    try:
        import rerun_cli

        exe = Path(rerun_cli.__file__).with_name("rerun")
        if exe.is_file() and os.access(exe, os.X_OK):
            return str(exe)
    except ImportError:  # pragma: no cover - rerun-sdk without its CLI package
        pass
    return shutil.which("rerun") or "rerun"


def viewer_command(rrd: Path, port: int, grpc_port: int) -> list[str]:
    """The ``rerun`` command line serving ``rrd`` on 127.0.0.1."""
    exe = _viewer_binary()
    return [exe, "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(port), "--port", str(grpc_port),
            str(rrd)]


def main(argv: list[str] | None = None) -> int:
    ap = _Parser(prog="python -m softgrasp view", description=__doc__.split("\n\n", 1)[1],
                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("target", type=Path, help="a run folder (its run.rrd) or an .rrd file")
    ap.add_argument("--port", type=int, default=9090, help="the web viewer's HTTP port (default 9090)")
    ap.add_argument("--grpc-port", type=int, default=9877, help="the port the recording is served on (default 9877)")
    ap.add_argument("--print-url", action="store_true", help="print the address and the command, serve nothing")
    a = ap.parse_args(argv)
    try:
        rrd = recording_path(a.target)
    except FileNotFoundError as e:
        print(f"softgrasp view: error: {e}", file=sys.stderr)
        return 2
    cmd = viewer_command(rrd, a.port, a.grpc_port)
    url = viewer_url(a.port, a.grpc_port)
    if a.print_url:
        print(url)
        print(" ".join(cmd))
        return 0
    if shutil.which(cmd[0]) is None and not Path(cmd[0]).is_file():
        print("softgrasp view: error: the `rerun` command is not on PATH (it comes with rerun-sdk: is the "
              "environment softgrasp was installed in active?)", file=sys.stderr)
        return 2
    print(f"softgrasp: serving {rrd} on 127.0.0.1; open {url}  (Ctrl-C stops)", flush=True)
    if os.name == "posix":  # become the viewer: no child left serving if this process is killed
        os.execv(cmd[0], cmd)
    try:  # pragma: no cover - Windows
        return subprocess.call(cmd)
    except KeyboardInterrupt:  # pragma: no cover
        return 0


if __name__ == "__main__":
    sys.exit(main())
