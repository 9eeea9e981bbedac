"""Fuzz sweeps: every numeric key at boundary and absurd values inside a multirun (issue 14, the
sweep half of scripts/fuzz_keys.py, whose keys, values and cheap base run it shares).

A key case is one real CLI sweep, ``python -m softgrasp run --multirun <base> key=v1,...,vk,<default>``:
the key's absurd values (±0, -1, 1e9, 1e-9, nan, inf; a list element one at a time, as in
fuzz_keys) and, last, its default, so that the default job runs after the bad ones in the same
process (the basic launcher) and shows that they neither lose nor poison it.  The base run is
fuzz_keys's (n=4, execute=dryrun unless the key is an ``execute.`` key, no images or plots).
Every third key's sweep runs under ``hydra/launcher=cores`` (2 workers; ``--cores-every``), the
others under the default launcher.  A value the CLI refuses before any job starts (exit 2: Hydra cannot type it)
is recorded as ``refused`` (its message must be one line naming the override) and the sweep is
run again without it.  Then the sweep cases of their own (:data:`SWEEP_CASES`): the launchers'
keys (``hydra.launcher.n_jobs``, ``batch_size``, ``verbose``, ``timeout``; slurm_local's
``timeout_min``, ``tasks_per_node``, ``nodes``, ``cpus_per_task``, ``mem_gb``), ``seed=-1,0``,
``n=0,4``, an empty value list, both launchers.

Each job of a sweep that ran is judged:

- ``ok`` / ``failed`` / ``refused`` (failed before any view, a config refusal): a complete
  result.json with that status, a SoftgraspError as its error type and no traceback in run.log;
- ``traceback``: result.json's error is not a SoftgraspError (a bug: the sweep prints one line,
  run.log keeps the traceback);
- ``over 60 s``: the job ran longer (worker.json's times, or the watchdog: the sweep is killed
  when a job folder has had no result.json for 60 s, and the values after it run in a new sweep);
- ``no result.json``: a job of the sweep without a complete result.json;
- ``lost``: the default job did not end ok (a bad job lost or poisoned it);
- ``summary``: summary.parquet/.csv missing, or without a row per job with result.json's status.

and the sweep as a whole: its exit code (0 when a job ended ok, 1 when none did, 2 for a
refusal), no ``Traceback`` on stderr, and a refusal in one line on stderr with no job run.

    python scripts/fuzz_sweeps.py                       # every key, 2 values each (~45 min here)
    python scripts/fuzz_sweeps.py --every 2             # every other key (~20 min); --offset 1: the others
    python scripts/fuzz_sweeps.py --values-per-key 7    # every value of every key (~2 h)
    python scripts/fuzz_sweeps.py --keys seed,grasp.grid --values nan,1e9 --no-cases
    python scripts/fuzz_sweeps.py --only-cases --out /tmp/sweeps.jsonl
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fuzz_keys as fk  # noqa: E402  (the keys, values, base run and refusal rule are shared)

ROOT = fk.ROOT
TIMEOUT_S = fk.TIMEOUT_S
#: keys issue 14 found unbounded (tests/test_fuzz.py's single-run sample): every value, whatever --values-per-key
NAMED_KEYS = ("seed", "noise.blur_sigma_px", "segment.open_px", "grasp.grid", "scan.samples", "execute.hold_s",
              "execute.timestep_s")
CHEAP = ["n=4", "execute=dryrun", "recording.images=false", "recording.plots=false"]
CORES = ["hydra/launcher=cores", "hydra.launcher.n_jobs=2"]
SLURM_LOCAL = ["hydra/launcher=slurm_local"]


def _launcher_cases() -> list[dict]:
    cases = []
    for v in fk.VALUES:
        for key in ("n_jobs", "batch_size", "verbose", "timeout"):
            iv = fk.value_for(1, v) if key != "timeout" else v
            cases.append({"name": f"cores hydra.launcher.{key}={v}",
                          "argv": ["hydra/launcher=cores", f"hydra.launcher.{key}={iv}", "seed=0,1"]})
    for key, values in (("timeout_min", ("0", "-1", "1000000000")), ("tasks_per_node", ("0", "-1", "1000000000")),
                        ("nodes", ("0", "2")), ("cpus_per_task", ("0", "-1")), ("mem_gb", ("0", "-1"))):
        for v in values:
            cases.append({"name": f"slurm_local hydra.launcher.{key}={v}",
                          "argv": SLURM_LOCAL + [f"hydra.launcher.{key}={v}", "seed=0,1"]})
    return cases


#: sweeps of their own: name, the overrides after the cheap base, and what each job must end as
#: (None: ok, failed or refused, whichever it is; a refusal of the whole sweep is judged as such)
SWEEP_CASES: list[dict] = [
    {"name": "seed=-1,0 (basic)", "argv": ["seed=-1,0"], "expect": ["refused", "ok"]},
    {"name": "seed=-1,0 (cores)", "argv": CORES + ["seed=-1,0"], "expect": ["refused", "ok"]},
    {"name": "n=0,4 (basic)", "argv": ["n=0,4"], "expect": ["refused", "ok"]},
    {"name": "n=0,4 (cores)", "argv": CORES + ["n=0,4"], "expect": ["refused", "ok"]},
    {"name": "seed=0,1 (hydra/launcher=basic)", "argv": ["hydra/launcher=basic", "seed=0,1"], "expect": ["ok", "ok"]},
    {"name": "seed=0,1 (hydra/launcher=cores)", "argv": ["hydra/launcher=cores", "seed=0,1"], "expect": ["ok", "ok"]},
    {"name": "seed=0,1 (hydra/launcher=slurm_local)", "argv": SLURM_LOCAL + ["seed=0,1"], "expect": ["ok", "ok"]},
    {"name": "empty value seed=", "argv": ["seed="]},
    {"name": "empty choice seed=choice()", "argv": ["seed=choice()"]},
    {"name": "empty list sweep seed=,", "argv": ["seed=,"]},
    {"name": "sweep of a hydra key hydra.launcher.n_jobs=1,2", "argv": ["hydra/launcher=cores", "hydra.launcher.n_jobs=1,2",
                                                                          "seed=0,1"]},
    {"name": "range sweep n=range(0,8,4)", "argv": ["n=range(0,8,4)"], "expect": ["refused", "ok"]},
    {"name": "every job bad seed=-1,-2", "argv": ["seed=-1,-2"], "expect": ["refused", "refused"]},
    {"name": "two swept keys, one bad k2=0.01,nan seed=0,1", "argv": ["k2=0.01,nan", "seed=0,1"],
     "expect": ["ok", "ok", "refused", "refused"]},
] + _launcher_cases()


def _softgrasp_errors() -> set[str]:
    sys.path.insert(0, str(ROOT))
    from softgrasp import errors

    return {name for name, obj in vars(errors).items()
            if isinstance(obj, type) and issubclass(obj, errors.SoftgraspError)}


def sweep_override(key: str, values: list[str]) -> str:
    """``key=v1,v2,...``; for a list element (``a.b[1]``) a sweep of whole lists, as fuzz_keys.override."""
    parts = [fk.override(key, v).split("=", 1) for v in values]
    return parts[0][0] + "=" + ",".join(p[1] for p in parts)


def pick_values(i: int, key: str, per_key: int, values: list[str]) -> list[str]:
    """The values of key number ``i``: every one for the named keys, else ``per_key`` of them,
    rotated from key to key so that each value is tried on about as many keys."""
    if key in NAMED_KEYS or per_key >= len(values):
        return list(values)
    return [values[(i * per_key + j) % len(values)] for j in range(per_key)]


# ------------------------------------------------------------------ one sweep through the CLI
def run_sweep(argv: list[str], sweep_dir: Path, n_jobs_hint: int) -> dict:
    """Run ``python -m softgrasp run --multirun <argv> hydra.sweep.dir=<sweep_dir>``, with a watchdog:
    a job folder without result.json for TIMEOUT_S, or no job at all for TIMEOUT_S + 30 s, kills the
    sweep (its process group: the sweep's own process and its workers)."""
    cmd = [sys.executable, "-m", "softgrasp", "run", "--multirun", *argv, f"hydra.sweep.dir={sweep_dir}"]
    out_f, err_f = tempfile.TemporaryFile("w+"), tempfile.TemporaryFile("w+")
    t0 = time.monotonic()
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=out_f, stderr=err_f, text=True, start_new_session=True)
    seen: dict[str, float] = {}
    killed = None
    deadline = t0 + TIMEOUT_S + 30 + TIMEOUT_S * max(1, n_jobs_hint)
    while p.poll() is None:
        time.sleep(0.5)
        now = time.monotonic()
        if sweep_dir.is_dir():
            for d in sweep_dir.iterdir():
                if d.is_dir() and d.name.isdigit() and not (d / "result.json").exists():
                    seen.setdefault(d.name, now)
                    if now - seen[d.name] > TIMEOUT_S:
                        killed = killed or f"job {d.name} had no result.json after {TIMEOUT_S:g} s"
        if killed is None and not seen and now - t0 > TIMEOUT_S + 30 and not (sweep_dir / "multirun.yaml").exists():
            killed = f"no job began in {TIMEOUT_S + 30:g} s"
        if killed is None and now > deadline:
            killed = "the sweep ran past its deadline"
        if killed:
            try:
                os.killpg(p.pid, signal.SIGKILL)  # the group of the sweep this call started
            except ProcessLookupError:
                pass
            p.wait()
            break
    wall = time.monotonic() - t0
    out_f.seek(0), err_f.seek(0)
    stdout, stderr = out_f.read(), err_f.read()
    out_f.close(), err_f.close()
    return {"cmd": cmd, "code": p.returncode, "stdout": stdout, "stderr": stderr, "wall_s": round(wall, 2),
            "killed": killed, "timed_out_jobs": sorted(k for k, t in seen.items()
                                                      if not (sweep_dir / k / "result.json").exists())}


def _stderr_problems(stderr: str) -> list[str]:
    """Lines of a sweep's stderr that are neither softgrasp's own (``softgrasp: ...``) nor Hydra's log."""
    odd = []
    for ln in stderr.splitlines():
        s = ln.strip()
        if not s or s.startswith("softgrasp:") or re.match(r"^\[\d{4}-\d\d-\d\d ", s):
            continue
        odd.append(s)
    return odd


def judge_jobs(sweep_dir: Path, n_expected: int, sg_errors: set[str]) -> tuple[list[dict], list[str]]:
    """(one verdict a job, the sweep's summary problems)."""
    jobs = []
    problems: list[str] = []
    for j in range(n_expected):
        d = sweep_dir / str(j)
        v: dict = {"job": j}
        rj = d / "result.json"
        data = None
        if rj.is_file():
            try:
                data = json.loads(rj.read_text())
            except ValueError:
                data = None
        if not isinstance(data, dict) or not {"status", "run_id", "timings_ms", "softgrasp_version"} <= set(data):
            v["verdict"] = "no result.json"
            v["message"] = "no job folder" if not d.is_dir() else "result.json missing or incomplete"
            jobs.append(v)
            continue
        status = data["status"]
        err = data.get("error") if isinstance(data.get("error"), dict) else {}
        msg = err.get("message") if err else None
        v.update(status=status, error_type=err.get("type"), message=msg)
        log = (d / "run.log").read_text(errors="replace") if (d / "run.log").is_file() else ""
        if status == "failed" and (err.get("type") not in sg_errors or "Traceback" in log):
            v["verdict"] = "traceback"
        elif status in ("ok", "failed"):
            v["verdict"] = "refused" if fk.refused_where(data, msg) else status
            if msg and "\n" in msg:
                v["multi_line"] = True
        else:
            v["verdict"] = f"status {status}"
        try:
            w = json.loads((d / "worker.json").read_text())
            v["seconds"] = round(float(w["end_unix_s"]) - float(w["start_unix_s"]), 2)
        except (OSError, ValueError, KeyError, TypeError):
            v["seconds"] = None
        if v["seconds"] is not None and v["seconds"] > TIMEOUT_S:
            v["verdict"] = "over 60 s"
        jobs.append(v)
    # the table: a row per job, each with result.json's status
    import pandas as pd

    pq, csv = sweep_dir / "summary.parquet", sweep_dir / "summary.csv"
    if not pq.is_file() or not csv.is_file():
        problems.append("no summary.parquet / summary.csv")
        return jobs, problems
    try:
        df = pd.read_parquet(pq)
    except Exception as e:  # noqa: BLE001 - an unreadable table is the finding
        problems.append(f"summary.parquet unreadable: {type(e).__name__}: {e}")
        return jobs, problems
    if len(df) != n_expected:
        problems.append(f"summary has {len(df)} rows for {n_expected} jobs")
    by_num = {int(r["job_num"]): r for _, r in df.iterrows() if r.get("job_num") == r.get("job_num")}
    for v in jobs:
        row = by_num.get(v["job"])
        want = v.get("status", "missing")
        if row is None:
            problems.append(f"job {v['job']}: no row")
        elif row["status"] != want:
            problems.append(f"job {v['job']}: row says {row['status']!r}, result.json {want!r}")
    return jobs, problems


def judge_sweep(run: dict, sweep_dir: Path, n_expected: int, sg_errors: set[str], expect: list | None = None) -> dict:
    """The verdict of one sweep that was not refused: per job and as a whole."""
    jobs, problems = judge_jobs(sweep_dir, n_expected, sg_errors)
    for j in run["timed_out_jobs"]:
        if int(j) < len(jobs):
            jobs[int(j)]["verdict"] = "over 60 s"
    if expect:
        for v, want in zip(jobs, expect):
            if want is not None and v["verdict"] not in (want, "traceback", "over 60 s", "no result.json"):
                v["unexpected"] = f"expected {want}"
    n_ok = sum(1 for v in jobs if v.get("status") == "ok")
    want_code = 0 if n_ok else 1
    bad = []
    if run["killed"]:
        bad.append(f"killed: {run['killed']}")
    elif run["code"] != want_code:
        bad.append(f"exit {run['code']} (expected {want_code})")
    if "Traceback" in run["stderr"]:
        bad.append("a traceback on stderr")
    if not run["killed"]:
        bad += problems
    odd = _stderr_problems(run["stderr"])
    return {"jobs": jobs, "sweep_problems": bad, "stray_stderr": odd[:5], "wall_s": run["wall_s"], "code": run["code"]}


def _refusal(run: dict) -> tuple[bool, str]:
    """(one clean line naming an override, the line) of a sweep the CLI refused."""
    lines = [ln for ln in run["stderr"].splitlines() if ln.strip() and not re.match(r"^\[\d{4}-", ln)]
    text = lines[0] if lines else ""
    clean = run["code"] == 2 and len(lines) == 1 and "Traceback" not in run["stderr"] \
        and text.startswith("softgrasp: error:")
    return clean, text


_DEFAULT_CFG = None


def composes(ov: str) -> bool:
    """Whether Hydra can type the override ``key=value`` into the default config (what the CLI's
    precheck composes): a cheap stand-in for composing it, checked against the CLI by the sweeps."""
    global _DEFAULT_CFG
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf

    if _DEFAULT_CFG is None:
        from softgrasp.compose import compose_config

        _DEFAULT_CFG = compose_config([])
    o = OverridesParser.create().parse_override(ov)
    try:
        OmegaConf.update(_DEFAULT_CFG.copy(), o.key_or_group, o.value(), merge=True)
    except Exception:  # noqa: BLE001 - any failure to type the value
        return False
    return True


def precheck_line(argv: list[str]) -> tuple[int | None, list[str]]:
    """The CLI's own precheck (softgrasp.__main__._precheck) of a multirun, in this process:
    (its exit code, None when it passes; the lines it printed on stderr)."""
    import contextlib
    import io

    from softgrasp.__main__ import _precheck
    from softgrasp.config import register_configs

    register_configs()
    err = io.StringIO()
    code = None
    with contextlib.redirect_stderr(err):
        try:
            _precheck(["--multirun", *argv])
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else 1
    return code, [ln for ln in err.getvalue().splitlines() if ln.strip()]


def fuzz_key(i: int, key: str, default, values: list[str], tmp: Path, sg_errors: set[str],
             cores_every: int = 3) -> list[dict]:
    """Every value of one key through sweeps of that key; one answer a value (and one for the default job).
    Key number ``i`` sweeps under hydra/launcher=cores when ``i % cores_every == cores_every - 1``."""
    dflt = fk._fmt(default)
    base = fk.overrides_for(key, dflt)[:-1]
    cores = cores_every > 0 and i % cores_every == cores_every - 1
    launcher = CORES if cores else []
    todo = [fk.value_for(default, v) for v in values]
    shown = dict(zip(todo, values))
    answers: list[dict] = []
    # a value Hydra cannot type refuses the whole sweep before any job: checked by the CLI's precheck
    # here, and kept out of the sweep that runs (a misprediction is caught by the CLI below)
    for v in [v for v in todo if not composes(fk.override(key, v))]:
        code, lines = precheck_line(base + [sweep_override(key, [v, dflt])])
        clean = code == 2 and len(lines) == 1 and lines[0].startswith("softgrasp: error:")
        answers.append({"key": key, "value": shown[v], "verdict": "refused" if clean else "bad refusal",
                        "message": lines[0] if lines else f"precheck passed (exit {code})", "where": "precheck",
                        "argv": base + [sweep_override(key, [v, dflt])]})
        todo.remove(v)
    attempt = 0
    while todo:
        attempt += 1
        sweep_dir = tmp / f"k{i}_{attempt}"
        swept = todo + [dflt]
        argv = launcher + base + [sweep_override(key, swept)]
        run = run_sweep(argv, sweep_dir, len(swept))
        common = {"key": key, "launcher": "cores" if cores else "basic", "sweep": sweep_dir.name}
        if run["code"] == 2 and not (sweep_dir / "0").exists():
            clean, line = _refusal(run)
            # which value: the one whose override the line quotes, else the first (the sweep's base)
            hit = next((v for v in todo if f"={fk.override(key, v).split('=', 1)[1]}" in line.replace(" ", "")
                        or f"={v}:" in line or f"={v} " in line), todo[0])
            answers.append({**common, "value": shown[hit], "verdict": "refused" if clean else "bad refusal",
                            "message": line, "wall_s": run["wall_s"], "where": "cli"})
            todo.remove(hit)
            continue
        verdict = judge_sweep(run, sweep_dir, len(swept), sg_errors, expect=[None] * len(todo) + ["ok"])
        done = []
        for v, job in zip(swept, verdict["jobs"]):
            is_default = job["job"] == len(swept) - 1
            a = {**common, "value": "default" if is_default else shown[v], "verdict": job["verdict"],
                 "status": job.get("status"), "message": job.get("message"), "seconds": job.get("seconds"),
                 "sweep_problems": verdict["sweep_problems"], "stray_stderr": verdict["stray_stderr"],
                 "sweep_wall_s": verdict["wall_s"]}
            if is_default and job["verdict"] not in ("ok",) and not run["killed"]:
                a["verdict"] = "lost"
            if job.get("multi_line"):
                a["multi_line"] = True
            if run["killed"] and job["verdict"] == "no result.json":
                continue  # not reached: run again in the next sweep
            answers.append(a)
            if not is_default:
                done.append(v)
        todo = [v for v in todo if v not in done]
        if not run["killed"]:
            break
        if not done:  # killed before any job ended: count the first as over 60 s and go on
            answers.append({**common, "value": shown[todo[0]], "verdict": "over 60 s", "message": run["killed"]})
            todo = todo[1:]
        else:
            shutil.rmtree(sweep_dir, ignore_errors=True)
    if not any(_bad(a) for a in answers):  # a clean key's sweep folders are not kept
        for d in tmp.glob(f"k{i}_*"):
            shutil.rmtree(d, ignore_errors=True)
    return answers


def fuzz_case(j: int, case: dict, tmp: Path, sg_errors: set[str]) -> dict:
    sweep_dir = tmp / f"case{j}"
    argv = CHEAP + case["argv"]
    n_guess = 2 if "," not in " ".join(case["argv"]) else 4
    run = run_sweep(argv, sweep_dir, n_guess)
    ans = {"case": case["name"], "argv": case["argv"], "wall_s": run["wall_s"], "code": run["code"]}
    jobs_run = sorted(int(d.name) for d in sweep_dir.iterdir() if d.is_dir() and d.name.isdigit()) \
        if sweep_dir.is_dir() else []
    if run["code"] == 2 and not jobs_run:
        clean, line = _refusal(run)
        ans.update(verdict="refused" if clean else "bad refusal", message=line)
        if case.get("expect") and clean:
            ans["verdict"] = "refused (whole sweep)"
        return ans
    n = len(case.get("expect") or []) or (max(jobs_run) + 1 if jobs_run else 2)
    v = judge_sweep(run, sweep_dir, n, sg_errors, expect=case.get("expect"))
    verdicts = [jb["verdict"] for jb in v["jobs"]]
    unexpected = [f"job {jb['job']}: {jb['verdict']} ({jb['unexpected']})" for jb in v["jobs"] if jb.get("unexpected")]
    bad_jobs = [x for x in verdicts if x in ("traceback", "over 60 s", "no result.json") or x.startswith("status")]
    ans.update(jobs=verdicts, messages=[jb.get("message") for jb in v["jobs"]], sweep_problems=v["sweep_problems"],
               stray_stderr=v["stray_stderr"], unexpected=unexpected,
               verdict="bad" if (bad_jobs or v["sweep_problems"] or unexpected) else "ran")
    if run["killed"] or bad_jobs:
        ans["stderr_tail"] = run["stderr"].strip().splitlines()[-3:]
    return ans


def _bad(a: dict) -> bool:
    return a.get("verdict") in ("traceback", "over 60 s", "no result.json", "lost", "bad refusal", "bad") \
        or bool(a.get("sweep_problems")) or bool(a.get("multi_line"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--keys", default="", help="comma-separated keys (default: every numeric key)")
    ap.add_argument("--values", default=",".join(fk.VALUES))
    ap.add_argument("--values-per-key", type=int, default=2,
                    help="values a key (rotated over the keys); the keys issue 14 named get every value")
    ap.add_argument("--every", type=int, default=1,
                    help="every k-th key only (the keys issue 14 named always): a sample for a shared machine")
    ap.add_argument("--offset", type=int, default=0, help="with --every k: the keys j with j %% k == offset")
    ap.add_argument("--cores-every", type=int, default=3,
                    help="every k-th key's sweep runs under hydra/launcher=cores (0: none)")
    ap.add_argument("--no-cases", action="store_true", help="only the key sweeps")
    ap.add_argument("--only-cases", action="store_true", help="only the sweep cases of their own")
    ap.add_argument("--cases", default="", help="only the sweep cases whose name contains one of these (comma-separated)")
    ap.add_argument("--out", default="", help="write every answer here (JSON lines)")
    args = ap.parse_args(argv)
    sg_errors = _softgrasp_errors()
    defaults = dict(fk.numeric_keys())
    keys = list(defaults)
    if args.keys:
        want = args.keys.split(",")
        keys = [k for k in keys if k in want or k.split("[")[0] in want]
    if args.every > 1:
        keys = [k for j, k in enumerate(keys) if j % args.every == args.offset % args.every
                or (k in NAMED_KEYS and args.offset % args.every == 0)]
    if args.only_cases:
        keys = []
    values = args.values.split(",")
    cases = [] if args.no_cases else [c for c in SWEEP_CASES if not args.cases
                                       or any(s in c["name"] for s in args.cases.split(","))]
    tmp = Path(tempfile.mkdtemp(prefix="softgrasp-fuzz-sweeps-"))
    sink = open(args.out, "w") if args.out else None
    answers, case_answers = [], []
    t_start = time.time()

    def emit(a):
        if sink:
            sink.write(json.dumps(a) + "\n")
            sink.flush()

    try:
        for i, key in enumerate(keys):
            vals = pick_values(i, key, args.values_per_key, values)
            for a in fuzz_key(i, key, defaults[key], vals, tmp, sg_errors, args.cores_every):
                answers.append(a)
                emit(a)
                if _bad(a):
                    print(f"  BAD {key}={a['value']}: {a['verdict']}: {a.get('message')} {a.get('sweep_problems') or ''}",
                          flush=True)
            print(f"[{i + 1}/{len(keys)}] {key} {vals} ({time.time() - t_start:.0f} s)", flush=True)
        for j, case in enumerate(cases):
            a = fuzz_case(j, case, tmp, sg_errors)
            case_answers.append(a)
            emit(a)
            print(f"[case {j + 1}/{len(cases)}] {case['name']}: {a['verdict']} {a.get('jobs', '')} "
                  f"({a['wall_s']} s){'  BAD' if _bad(a) else ''}", flush=True)
            if _bad(a):
                print(f"    {a.get('message') or ''} {a.get('sweep_problems') or ''} {a.get('unexpected') or ''} "
                      f"{a.get('stderr_tail') or ''}", flush=True)
    finally:
        if sink:
            sink.close()
    counts: dict[str, int] = {}
    for a in answers:
        counts[a["verdict"]] = counts.get(a["verdict"], 0) + 1
    ccounts: dict[str, int] = {}
    for a in case_answers:
        ccounts[a["verdict"]] = ccounts.get(a["verdict"], 0) + 1
    n_sweeps = len({a["sweep"] for a in answers if "sweep" in a}) + len(case_answers)
    bad = [a for a in answers + case_answers if _bad(a)]
    slow = [a for a in answers if (a.get("seconds") or 0) > TIMEOUT_S or a["verdict"] == "over 60 s"]
    stray = [a for a in answers + case_answers if a.get("stray_stderr")]
    print(f"\nfuzz_sweeps: {len(keys)} keys, {len(answers)} key cases (jobs and refusals, defaults included), "
          f"{len(case_answers)} sweep cases, {n_sweeps} sweeps in {time.time() - t_start:.0f} s")
    if answers:
        print("key cases: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    if case_answers:
        print("sweep cases: " + ", ".join(f"{k} {v}" for k, v in sorted(ccounts.items())))
    print(f"tracebacks {sum(1 for a in answers if a['verdict'] == 'traceback')}, over 60 s {len(slow)}, "
          f"missing result.json {sum(1 for a in answers if a['verdict'] == 'no result.json')}, "
          f"lost default jobs {counts.get('lost', 0)}, bad in all {len(bad)}; "
          f"sweeps with stray stderr lines {len(stray)}")
    for a in bad:
        print(f"  {a.get('key', a.get('case'))}={a.get('value', '')}: {a['verdict']}: {a.get('message') or ''} "
              f"{a.get('sweep_problems') or ''} {a.get('unexpected') or ''}")
    for a in stray[:5]:
        print(f"  stray stderr, {a.get('key', a.get('case'))}={a.get('value', '')}: {a['stray_stderr'][:2]}")
    if not bad:
        shutil.rmtree(tmp, ignore_errors=True)
    else:
        print(f"sweep folders kept in {tmp}")
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
