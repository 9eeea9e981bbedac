"""Fuzz every numeric key of a default single run at boundary and absurd values (issue 14, items 6-7).

Each case is ``key=value`` on top of a default run, with value one of ±0, -1, 1e9, 1e-9, nan,
inf; a list of numbers (``camera.image_size``, ``object.vertices_mm``, ...) is fuzzed one
element at a time (``camera.image_size[0]=1e9`` is the override ``camera.image_size=[1e9,480]``).
To keep it fast a case runs with ``execute=dryrun`` unless the key is an ``execute.`` key (then
MuJoCo runs), with n=4 unless the key is ``n``, and without images or plots in the recording
unless the key is about them.  What the CLI does is done in one worker process: compose the
config (a failure there is the CLI's one-line refusal), then ``run_pipeline`` into a fresh run
folder.  A case is judged:

- ``refused``: composition failed, or a SoftgraspError before the first stage ran, or a
  ConfigError from the capture rig before it took a view (one line, exit 2 in the CLI;
  result.json, when written, says ``failed``);
- ``ok`` / ``failed``: the run ended with that status and a complete result.json;
- ``traceback``: any other exception (the CLI would print a traceback);
- ``over 60 s``: no answer in 60 s (the worker is killed and restarted);
- ``crash``: the worker died (an abort in C code, the memory limit);
- ``no result.json``: the run ended without writing it.

A sample of the refusals (``--cli N``) is also run through ``python -m softgrasp run`` to check
that the message is one line on stderr with exit code 2.

    python scripts/fuzz_keys.py                 # all keys; a table of counts at the end
    python scripts/fuzz_keys.py --keys seed,grasp.grid --values nan,1e9
    python scripts/fuzz_keys.py --out /tmp/fuzz.jsonl --cli 10

One process at a time (the worker), memory capped at --mem-gb (default 6) so an absurd
allocation is a MemoryError, not a swapped machine.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VALUES = ["0", "-0.0", "-1", "1e9", "1e-9", "nan", "inf"]
TIMEOUT_S = 60.0
BASE = ["n=4", "execute=dryrun", "recording.images=false", "recording.plots=false"]


def _fmt(v) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
    return json.dumps(v)


_TREE: dict | None = None


def default_tree() -> dict:
    """The default run's config as plain containers (composed once)."""
    global _TREE
    if _TREE is None:
        sys.path.insert(0, str(ROOT))
        from omegaconf import OmegaConf

        from softgrasp.compose import compose_config

        _TREE = OmegaConf.to_container(compose_config([]), resolve=True)
    return _TREE


def numeric_keys() -> list[tuple[str, object]]:
    """Every numeric leaf of the default run's config: (dotted key, or key[i] / key[i][j], default)."""
    tree = default_tree()
    out: list[tuple[str, object]] = []

    def walk(node, key):
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, f"{key}.{k}" if key else str(k))
        elif isinstance(node, list):
            for i, v in enumerate(node):
                walk(v, f"{key}[{i}]")
        elif isinstance(node, (int, float)) and not isinstance(node, bool):
            out.append((key, node))

    walk(tree, "")
    return out


def override(key: str, value: str) -> str:
    """``key=value``; for an element ``a.b[1]`` or ``a.b[1][0]``, the whole list with that element replaced."""
    if "[" not in key:
        return f"{key}={value}"
    base = key.split("[", 1)[0]
    idx = [int(p.rstrip("]")) for p in key.split("[")[1:]]
    lst = default_tree()
    for part in base.split("."):
        lst = lst[part]
    lst = json.loads(json.dumps(lst))
    holder = lst
    for i in idx[:-1]:
        holder = holder[i]
    holder[idx[-1]] = "@@"
    text = json.dumps(lst).replace(" ", "").replace('"@@"', value)
    return f"{base}={text}"


def value_for(default, value: str) -> str:
    """An integer key gets 1e9 as the integer 1000000000 (Hydra refuses '1e9' for an int: that
    would test only the parser); everything else as written."""
    if isinstance(default, int) and not isinstance(default, bool) and value == "1e9":
        return "1000000000"
    return value


def overrides_for(key: str, value: str) -> list[str]:
    base = [b for b in BASE
            if not (key.startswith("execute.") and b.startswith("execute="))
            and not (key == "n" and b.startswith("n="))]
    return base + [override(key, value)]


def refused_where(data: dict, message: str | None) -> str | None:
    """Where a failed run's result.json says it was refused before any view was taken (a config
    refusal: ``validate/build`` before the first stage, ``rig`` by the capture rig before its
    first view), or None when a stage ran.  Shared with scripts/fuzz_sweeps.py."""
    if data.get("status") != "failed":
        return None
    ran = [k for k in (data.get("timings_ms") or {}) if k not in ("setup", "total", "recording")]
    if not ran:
        return "validate/build"
    views = [v for v in (data.get("views") or []) if isinstance(v, dict) and v.get("status") != "skipped"]
    if str(message or "").startswith("config key") and not views:
        return "rig"
    return None


# ------------------------------------------------------------------ worker
def worker(mem_gb: float) -> None:
    """Read one JSON case a line on stdin; answer one JSON line on stdout."""
    import resource

    limit = int(mem_gb * (1 << 30))
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    sys.path.insert(0, str(ROOT))
    import warnings

    warnings.simplefilter("ignore")  # a warning is not a failure here; the CLI shows it as one line
    from softgrasp.__main__ import _one_line
    from softgrasp.compose import compose_config
    from softgrasp.errors import SoftgraspError
    from softgrasp.pipeline import run_pipeline

    out = sys.stdout
    sys.stdout = sys.stderr  # anything the run prints must not mix with the answers
    for line in sys.stdin:
        case = json.loads(line)
        run_dir = Path(case["run_dir"])
        t0 = time.perf_counter()
        ans = {"key": case["key"], "value": case["value"]}
        try:
            cfg = compose_config(case["overrides"])
        except Exception as e:  # noqa: BLE001 - the CLI's precheck: one line, exit 2
            ans.update(outcome="refused", where="compose", message=_one_line(e))
        else:
            try:
                res = run_pipeline(cfg, run_dir, progress=False)
                ans.update(outcome=res["status"], message=res.get("error"))
            except SoftgraspError as e:
                ans.update(outcome="failed", message=str(e))
            except MemoryError as e:
                ans.update(outcome="traceback", message=f"MemoryError: {e}")
            except Exception as e:  # noqa: BLE001 - the point of the fuzz
                ans.update(outcome="traceback", message=f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")
            rj = run_dir / "result.json"
            if not rj.exists():
                ans["no_result"] = True
            else:
                try:
                    data = json.loads(rj.read_text())
                    ans["result_status"] = data.get("status")
                    where = refused_where(data, ans.get("message"))
                    if ans["outcome"] == "failed" and where:
                        ans["outcome"], ans["where"] = "refused", where
                except ValueError:
                    ans["no_result"] = True
        ans["seconds"] = round(time.perf_counter() - t0, 2)
        ans["one_line"] = "\n" not in (ans.get("message") or "")
        out.write(json.dumps(ans) + "\n")
        out.flush()


class Worker:
    def __init__(self, mem_gb: float):
        self.mem_gb = mem_gb
        self.p = None

    def start(self):
        self.p = subprocess.Popen([sys.executable, __file__, "--worker", "--mem-gb", str(self.mem_gb)],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                  text=True, cwd=ROOT, bufsize=1)

    def ask(self, case: dict, timeout: float) -> dict | None:
        """The answer, None when the worker took longer than ``timeout`` (killed) or died ('crash')."""
        if self.p is None or self.p.poll() is not None:
            self.start()
        self.p.stdin.write(json.dumps(case) + "\n")
        self.p.stdin.flush()
        # the first case of a fresh worker also pays for its imports
        ready, _, _ = select.select([self.p.stdout], [], [], timeout)
        if not ready:
            self.stop()
            return None
        line = self.p.stdout.readline()
        if not line:
            self.stop()
            return {"outcome": "crash", "message": "the worker died"}
        return json.loads(line)

    def stop(self):
        if self.p is not None:
            if self.p.poll() is None:
                self.p.kill()  # our own child, by its handle
                self.p.wait()
            for f in (self.p.stdin, self.p.stdout):
                f.close()
        self.p = None


def run_cli(overrides: list[str], tmp: Path) -> tuple[int, list[str]]:
    p = subprocess.run([sys.executable, "-m", "softgrasp", "run", *overrides, f"hydra.run.dir={tmp}"],
                       cwd=ROOT, capture_output=True, text=True, timeout=180)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    return p.returncode, lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--mem-gb", type=float, default=6.0)
    ap.add_argument("--keys", default="", help="comma-separated keys (default: every numeric key)")
    ap.add_argument("--values", default=",".join(VALUES))
    ap.add_argument("--out", default="", help="write every case's answer here (JSON lines)")
    ap.add_argument("--cli", type=int, default=8, help="refusals re-run through the CLI to check their line")
    args = ap.parse_args(argv)
    if args.worker:
        worker(args.mem_gb)
        return 0
    defaults = dict(numeric_keys())
    keys = list(defaults)
    if args.keys:
        want = args.keys.split(",")
        keys = [k for k in keys if k in want or k.split("[")[0] in want]
    values = args.values.split(",")
    tmp = Path(tempfile.mkdtemp(prefix="softgrasp-fuzz-"))
    w = Worker(args.mem_gb)
    answers = []
    sink = open(args.out, "w") if args.out else None
    t_start = time.time()
    try:
        # the worker's imports (mujoco, rerun, hydra) on a warm-up case, not on the first real one
        w.ask({"key": "-", "value": "-", "overrides": ["object.height_mm=-1"], "run_dir": str(tmp / "warm")}, 120)
        for i, key in enumerate(keys):
            for value in values:
                ovs = overrides_for(key, value_for(defaults[key], value))
                case = {"key": key, "value": value, "overrides": ovs, "run_dir": str(tmp / f"c{len(answers)}")}
                t0 = time.perf_counter()
                ans = w.ask(case, TIMEOUT_S)
                if ans is None:
                    ans = {"key": key, "value": value, "outcome": "over 60 s", "seconds": TIMEOUT_S}
                ans.setdefault("key", key)
                ans.setdefault("value", value)
                ans["overrides"] = ovs
                ans["wall_s"] = round(time.perf_counter() - t0, 2)
                answers.append(ans)
                if sink:
                    sink.write(json.dumps(ans) + "\n")
                    sink.flush()
                bad = ans["outcome"] in ("traceback", "over 60 s", "crash") or ans.get("no_result")
                if bad:
                    print(f"  BAD {key}={value}: {ans['outcome']}: {ans.get('message')}", flush=True)
            print(f"[{i + 1}/{len(keys)}] {key} ({time.time() - t_start:.0f} s)", flush=True)
    finally:
        w.stop()
        if sink:
            sink.close()
    # a sample of refusals through the real CLI: exit 2 and one line on stderr
    cli_bad, cli_tried = [], 0
    refused = [a for a in answers if a["outcome"] == "refused"]
    step = max(1, len(refused) // max(1, args.cli)) if args.cli else 0
    for a in refused[::step][:args.cli] if step else []:
        cli_tried += 1
        code, lines = run_cli(a["overrides"], tmp / f"cli{cli_tried}")
        if code != 2 or len(lines) != 1 or "Traceback" in " ".join(lines):
            cli_bad.append((a["overrides"], code, lines[:3]))
    counts: dict[str, int] = {}
    for a in answers:
        counts[a["outcome"]] = counts.get(a["outcome"], 0) + 1
    no_result = [a for a in answers if a.get("no_result") and a["outcome"] != "refused"]
    multi = [a for a in answers if a["outcome"] in ("refused", "failed") and not a.get("one_line", True)]
    slow = [a for a in answers if a.get("wall_s", 0) > TIMEOUT_S or a["outcome"] == "over 60 s"]
    print(f"\nfuzz_keys: {len(keys)} keys x {len(values)} values = {len(answers)} cases in "
          f"{time.time() - t_start:.0f} s")
    print("outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    print(f"tracebacks {counts.get('traceback', 0)}, crashes {counts.get('crash', 0)}, over 60 s {len(slow)}, "
          f"missing result.json {len(no_result)}, multi-line messages {len(multi)}, "
          f"CLI refusals checked {cli_tried} (bad {len(cli_bad)})")
    for a in answers:
        if a["outcome"] in ("traceback", "over 60 s", "crash") or a in no_result or a in multi:
            print(f"  {a['key']}={a['value']}: {a['outcome']}: {a.get('message')}")
    for ovs, code, lines in cli_bad:
        print(f"  CLI {ovs}: exit {code}: {lines}")
    slowest = sorted(answers, key=lambda a: -a.get("wall_s", 0))[:5]
    print("slowest: " + ", ".join(f"{a['key']}={a['value']} {a.get('wall_s')} s" for a in slowest))
    ok = not (counts.get("traceback") or counts.get("crash") or slow or no_result or multi or cli_bad)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
