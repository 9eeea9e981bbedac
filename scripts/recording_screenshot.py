"""A screenshot of a recording in the real rerun web viewer, headless: docs/recording.png.

    python scripts/recording_screenshot.py outputs/<date>/<time> --out docs/recording.png

Serves the recording as ``python -m softgrasp view`` does (rerun's own web viewer on 127.0.0.1),
opens it in headless Chromium with software GL (SwiftShader through ANGLE: no GPU, no display),
waits for the viewer to load and draw, and saves what a user sees without a click.  Chromium is
driven over its DevTools protocol with nothing but the standard library (a minimal WebSocket
client), so the script needs no package beyond softgrasp's.  Needs ``chromium`` on PATH
(``apt-get install chromium``) or ``--chromium PATH``.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from softgrasp.tools.view import recording_path, viewer_command, viewer_url


class _WebSocket:
    """The client side of RFC 6455, text frames only: enough for the DevTools protocol."""

    def __init__(self, url: str, timeout: float = 60.0):
        assert url.startswith("ws://")
        host_port, path = url[5:].split("/", 1)
        host, port = host_port.split(":")
        self.sock = socket.create_connection((host, int(port)), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET /{path} HTTP/1.1\r\nHost: {host_port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
                           ).encode())
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.sock.recv(1)
        if b" 101 " not in head.split(b"\r\n", 1)[0]:
            raise ConnectionError(f"DevTools refused the WebSocket: {head[:80]!r}")
        self._id = 0

    def _recv_exact(self, n: int) -> bytes:
        buf = b""
        while len(buf) < n:
            chunk = self.sock.recv(n - len(buf))
            if not chunk:
                raise ConnectionError("DevTools closed the connection")
            buf += chunk
        return buf

    def send(self, text: str) -> None:
        data = text.encode()
        mask = os.urandom(4)
        n = len(data)
        head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else
                                bytes([0x80 | 126]) + struct.pack(">H", n) if n < 65536 else
                                bytes([0x80 | 127]) + struct.pack(">Q", n))
        self.sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

    def recv(self) -> str:
        parts = []
        while True:
            b0, b1 = self._recv_exact(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._recv_exact(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._recv_exact(8))[0]
            payload = self._recv_exact(n)
            if b0 & 0x0F in (0x1, 0x0):
                parts.append(payload)
                if b0 & 0x80:
                    return b"".join(parts).decode()

    def call(self, method: str, **params) -> dict:
        self._id += 1
        self.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.recv())
            if msg.get("id") == self._id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})


def _stop_group(p: subprocess.Popen) -> None:
    """SIGTERM to the process group ``p`` leads (it and every child), SIGKILL after 10 s."""
    import signal

    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(p.pid, sig)
        except ProcessLookupError:
            return
        try:
            p.wait(10)
            return
        except subprocess.TimeoutExpired:
            continue


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_http(url: str, timeout: float) -> None:
    t0 = time.monotonic()
    while True:
        try:
            with urllib.request.urlopen(url, timeout=2):
                return
        except OSError:
            if time.monotonic() - t0 > timeout:
                raise TimeoutError(f"nothing answered at {url} within {timeout:.0f} s") from None
            time.sleep(0.3)


def screenshot(rrd: Path, out: Path, chromium: str, size: tuple[int, int] = (1600, 1000), wait_s: float = 40.0,
               fragment: str = "") -> None:
    """Serve ``rrd``, load it in headless Chromium, wait ``wait_s`` seconds, write the PNG ``out``."""
    port, grpc, dbg = _free_port(), _free_port(), _free_port()
    # its own process group: `rerun` on PATH is a Python wrapper around the viewer's binary, and
    # terminating the wrapper alone left the binary serving (and spending a core) after the script
    server = subprocess.Popen(viewer_command(rrd, port, grpc), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    profile = tempfile.mkdtemp(prefix="sg_chromium_")
    browser = None
    try:
        _wait_http(f"http://127.0.0.1:{port}/", 30)
        browser = subprocess.Popen(
            [chromium, "--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
             "--ignore-gpu-blocklist", "--enable-webgl", f"--window-size={size[0]},{size[1]}",
             f"--remote-debugging-port={dbg}", "--remote-debugging-address=127.0.0.1",
             f"--user-data-dir={profile}", "--no-first-run", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        _wait_http(f"http://127.0.0.1:{dbg}/json/version", 30)
        with urllib.request.urlopen(f"http://127.0.0.1:{dbg}/json/list", timeout=5) as r:
            page = next(t for t in json.load(r) if t.get("type") == "page")
        ws = _WebSocket(page["webSocketDebuggerUrl"])
        ws.call("Emulation.setDeviceMetricsOverride", width=size[0], height=size[1], deviceScaleFactor=1,
                mobile=False)
        ws.call("Page.navigate", url=viewer_url(port, grpc) + fragment)
        time.sleep(wait_s)  # the wasm viewer loads, streams the recording and draws it
        ws.sock.settimeout(600)  # a software-rasterised frame of a busy viewer can take minutes on 2 cores
        shot = ws.call("Page.captureScreenshot", format="png")
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(base64.b64decode(shot["data"]))
    finally:
        for p in (browser, server):
            if p is not None:
                _stop_group(p)
        shutil.rmtree(profile, ignore_errors=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("target", type=Path, help="a run folder or an .rrd")
    ap.add_argument("--out", type=Path, default=Path("docs/recording.png"))
    ap.add_argument("--wait", type=float, default=40.0, help="seconds to let the viewer load and draw")
    ap.add_argument("--size", default="1600x1000", help="the browser window, WxH pixels")
    ap.add_argument("--fragment", default="", help="appended to the viewer's address (e.g. '#when=view@35')")
    ap.add_argument("--chromium", default=shutil.which("chromium") or shutil.which("chromium-browser") or "")
    a = ap.parse_args()
    if not a.chromium:
        print("recording_screenshot: error: no chromium on PATH (apt-get install chromium, or --chromium PATH)",
              file=sys.stderr)
        return 2
    w, h = (int(v) for v in a.size.lower().split("x"))
    screenshot(recording_path(a.target), a.out, a.chromium, (w, h), a.wait, a.fragment)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
