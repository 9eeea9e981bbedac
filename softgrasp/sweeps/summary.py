"""One table of a sweep: every job folder's overrides and ``result.json``, one row a run.

A Hydra multirun leaves, in its sweep folder, ``multirun.yaml`` and one folder per job
(``hydra.sweep.subdir``, the job number by default) holding ``.hydra/overrides.yaml``,
``.hydra/config.yaml`` and, once the run has ended, ``result.json``.  :func:`collect`
reads them back; it is shared by the end-of-sweep callback and ``softgrasp report``.

Columns (see docs/sweeps.md):

    job, job_num                 the job folder (relative to the sweep folder) and its number
    <override keys>              every key of the job's overrides (``k2``, ``object``,
                                 ``execute.friction``...), typed as Hydra parses them
    status, error_type, error    ok / failed / interrupted from result.json; or
                                 missing (a job folder without result.json: running or killed),
                                 corrupt (an unreadable result.json or overrides.yaml),
                                 not_started (a job of multirun.yaml that has no folder yet)
    object, n, k1, k2, seed,     the run's identity from .hydra/config.yaml (when not an
    noise, pipeline, execute,    override already); ``noise``, ``pipeline``, ``execute``,
    scan, segment,               ``scan``, ``segment`` are the group options' names (the last
    execute.friction             three from .hydra/hydra.yaml's runtime choices)
    metrics.*, grasp.*, hull.*,  the scalar leaves of result.json under those keys, dotted
    edges.*, execute.*,          (``grasp.contact_kinds`` joined: ``edge-edge``, ``edge-vertex``,
    timings_ms.*                 ``vertex-edge``, ``vertex-vertex``: c1's kind first)
    views.used, views.skipped    how many views were used / skipped; views.taken how many were taken
    nbv.*                        capture.policy=nbv: views_taken, stop_reason, choose_ms_median, ...
    run_id, softgrasp_version    from result.json
    worker.*                     host, pid, job_id, start/end time of the job's process
                                 (worker.json, written by the callback)

A run that ended ok may still have dropped its object: :func:`grasp_outcome` says what the
grasp did (held, slipped, collided, not executed) and :func:`grasp_counts` counts it over the
ok runs, apart from the runs that failed.

Degenerate input: a folder that does not exist, is empty, or is not a sweep (no
``multirun.yaml`` and no job folder) raises :class:`~softgrasp.errors.InputError`.
"""

from __future__ import annotations

import io
import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from softgrasp.io.atomic import write_bytes, write_text
from softgrasp.errors import InputError
from softgrasp.sweeps.outcome import COLLIDED, HELD, NOT_EXECUTED, SLIPPED, grasp_outcome

__all__ = ["collect", "write_summary", "swept_keys", "job_dirs", "status_counts", "grasp_outcome", "grasp_counts",
           "axial_mean_std", "AXIAL_COLUMNS", "INTERRUPTED",
           "SUMMARY_PARQUET", "SUMMARY_CSV", "OK", "MISSING", "CORRUPT", "NOT_STARTED",
           "HELD", "SLIPPED", "COLLIDED", "NOT_EXECUTED"]

SUMMARY_PARQUET, SUMMARY_CSV = "summary.parquet", "summary.csv"
OK, MISSING, CORRUPT, NOT_STARTED = "ok", "missing", "corrupt", "not_started"
INTERRUPTED = "interrupted"  # result.json's status of a run cut by Ctrl-C or SIGTERM
#: the table's angles that are equal mod 180° (a closing line): aggregate them with axial_mean_std
AXIAL_COLUMNS = ("grasp.theta_deg", "grasp.theta_paper_deg", "metrics.theta_true_optimum_deg")
_SECTIONS = ("metrics", "grasp", "hull", "edges", "execute", "timings_ms", "nbv")
_IDENTITY = (("object", ("object", "name")), ("n", ("n",)), ("k1", ("k1",)), ("k2", ("k2",)),
             ("seed", ("seed",)), ("noise", ("noise", "name")), ("pipeline", ("pipeline", "name")),
             ("execute.friction", ("execute", "friction")))
#: group columns whose option's name only Hydra's record of the choices holds (.hydra/hydra.yaml)
_CHOICES = ("execute", "scan", "segment")
_BASIC_SWEEPER = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"

try:  # the C loader is ~10x faster on 200 config files
    _Loader = yaml.CSafeLoader
except AttributeError:  # pragma: no cover - PyYAML built without libyaml
    _Loader = yaml.SafeLoader


def _load_yaml(path: Path):
    with open(path, encoding="utf-8") as f:
        return yaml.load(f, Loader=_Loader)


def job_dirs(sweep_dir: Path) -> list[Path]:
    """The job folders under ``sweep_dir``: folders holding ``.hydra/overrides.yaml``, in job order.

    Hidden folders (``.submitit``, ...) are skipped; numeric names sort as numbers.
    """
    sweep_dir = Path(sweep_dir)
    found = []
    for hydra_dir in sweep_dir.rglob(".hydra"):
        job = hydra_dir.parent
        rel = job.relative_to(sweep_dir)
        if rel == Path(".") or any(p.startswith(".") for p in rel.parts):
            continue
        if (hydra_dir / "overrides.yaml").is_file():
            found.append(job)

    def order(p: Path):
        rel = p.relative_to(sweep_dir).as_posix()
        return (0, int(rel), "") if rel.isdigit() else (1, 0, rel)

    return sorted(found, key=order)


def _parse_overrides(lines: list[str]) -> dict:
    """{key: typed value} of one job's overrides, as Hydra's grammar reads them."""
    out = {}
    for line in lines:
        kv = _parse_override(str(line))
        if kv is not None:
            out[kv[0]] = kv[1]
    return out


def _parse_override(line: str) -> tuple[str, object] | None:
    """(key, typed value) of one override line, None for a delete.  The parse is the compose cache's
    (cached: a sweep's jobs repeat the same few lines; Hydra's grammar took 0.9 s of reading 200 jobs)."""
    from softgrasp.sweeps.compose_cache import parse_line

    o = parse_line(line)
    if o.is_delete():
        return None
    key = o.key_or_group + (f"@{o.package}" if o.package else "")
    try:
        v = o.value()
    except Exception:  # noqa: BLE001 - a value Hydra cannot type stays its text
        v = o.get_value_element_as_str()
    if isinstance(v, (list, dict, tuple)) or not isinstance(v, (str, int, float, bool, type(None))):
        v = o.get_value_element_as_str()
    return key, v


def _scalar(v) -> bool:
    return v is None or isinstance(v, (str, int, float, bool))


def _leaves(prefix: str, d: dict, out: dict) -> None:
    for k, v in d.items():
        key = f"{prefix}.{k}"
        if isinstance(v, dict):
            _leaves(key, v, out)
        elif _scalar(v):
            out[key] = v


def _flatten_result(res: dict) -> dict:
    """The table's columns of one result.json (scalar leaves, dotted)."""
    row: dict = {"status": res.get("status")}
    err = res.get("error")
    if isinstance(err, dict):
        row["error_type"], row["error"] = err.get("type"), err.get("message")
    elif err is not None:
        row["error_type"], row["error"] = None, str(err)
    for key in ("object", "n", "k1", "k2", "seed"):
        if res.get(key) is not None:
            row[key] = res[key]
    for sec in _SECTIONS:
        if isinstance(res.get(sec), dict):
            _leaves(sec, res[sec], row)
        if sec == "grasp" and isinstance(res.get(sec), dict) and isinstance(res[sec].get("contact_kinds"), list):
            row["grasp.contact_kinds"] = "-".join(str(k) for k in res[sec]["contact_kinds"])
    for sl in res.get("slices") or []:  # views at several heights: each slice's outcome, by its height
        if isinstance(sl, dict) and isinstance(sl.get("z_mm"), (int, float)):
            pre = f"slices.z{float(sl['z_mm']):g}"
            row[f"{pre}.status"] = sl.get("status")
            for key in ("iou", "iou_vs_exact", "hausdorff_mm_vs_exact"):
                row[f"{pre}.{key}"] = (sl.get("metrics") or {}).get(key)
            row[f"{pre}.J"] = (sl.get("grasp") or {}).get("J")
    views = res.get("views")
    if isinstance(views, list):
        st = Counter(v.get("status") for v in views if isinstance(v, dict))
        row["views.used"], row["views.skipped"] = st.get("used", 0), len(views) - st.get("used", 0)
        row["views.taken"] = len(views)  # capture.policy=nbv stops early: the views it took
    row["run_id"], row["softgrasp_version"] = res.get("run_id"), res.get("softgrasp_version")
    return row


def _identity(cfg: dict) -> dict:
    out = {}
    for col, path in _IDENTITY:
        node = cfg
        for p in path:
            node = node.get(p) if isinstance(node, dict) else None
        if node is not None and _scalar(node):
            out[col] = node
    return out


def _read_job(sweep_dir: Path, job: Path) -> tuple[dict, list[str], list[str] | None]:
    """(row, override keys, override strings or None when .hydra/overrides.yaml is unreadable) of one job folder."""
    rel = job.relative_to(sweep_dir).as_posix()
    row: dict = {"job": rel, "job_num": int(rel) if rel.isdigit() else None}
    problems = []
    lines: list[str] | None = None
    keys: list[str] = []
    try:
        loaded = _load_yaml(job / ".hydra" / "overrides.yaml") or []
        if not isinstance(loaded, list):
            raise ValueError("not a list of overrides")
        ov = _parse_overrides(loaded)
        lines, keys = [str(x) for x in loaded], list(ov)
        row.update(ov)
    except Exception as e:  # noqa: BLE001 - a damaged file is a row, not a crash
        problems.append(f".hydra/overrides.yaml: {_first_line(e)}")
        row["_bad_overrides"] = _first_line(e)  # for collect's warning (popped there)
    try:
        cfg = _load_yaml(job / ".hydra" / "config.yaml")
        for k, v in _identity(cfg if isinstance(cfg, dict) else {}).items():
            row.setdefault(k, v)
    except FileNotFoundError:
        pass
    except Exception as e:  # noqa: BLE001
        problems.append(f".hydra/config.yaml: {_first_line(e)}")
    try:
        choices = ((_load_yaml(job / ".hydra" / "hydra.yaml") or {}).get("hydra", {}).get("runtime", {})
                   .get("choices", {}))
        for k in _CHOICES:
            if isinstance(choices.get(k), str):
                row.setdefault(k, choices[k])
    except FileNotFoundError:
        pass
    except Exception as e:  # noqa: BLE001
        problems.append(f".hydra/hydra.yaml: {_first_line(e)}")
    res_path = job / "result.json"
    if not res_path.is_file():
        row.update(status=MISSING, error_type=None,
                   error="no result.json: the job is still running, or it was killed")
    else:
        try:
            res = json.loads(res_path.read_text(encoding="utf-8"))
            if not isinstance(res, dict) or "status" not in res:
                raise ValueError("not a softgrasp result (no 'status')")
        except Exception as e:  # noqa: BLE001
            row.update(status=CORRUPT, error_type=type(e).__name__, error=f"result.json: {_first_line(e)}")
        else:
            for k, v in _flatten_result(res).items():
                if k in keys and k in row:
                    continue  # the override names the swept value; the result repeats it
                row[k] = v
    if problems and row.get("status") in (OK, MISSING):
        row.update(status=CORRUPT, error_type="InputError", error="; ".join(problems))
    try:
        w = json.loads((job / "worker.json").read_text(encoding="utf-8"))
        for k, v in w.items():
            if _scalar(v):
                row[f"worker.{k}"] = v
    except Exception:  # noqa: BLE001 - optional metadata
        pass
    return row, keys, lines


def _first_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return text[0] if text else type(e).__name__


def _expected_jobs(sweep_dir: Path) -> list[list[str]] | None:
    """Every job's overrides as multirun.yaml's basic sweep expands them; None when unknown."""
    path = sweep_dir / "multirun.yaml"
    if not path.is_file():
        return None
    try:
        from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
        from hydra.core.override_parser.overrides_parser import OverridesParser

        h = (_load_yaml(path) or {}).get("hydra", {})
        if h.get("sweeper", {}).get("_target_") != _BASIC_SWEEPER:
            return None  # other sweepers (optuna, ...) decide their jobs as they go
        params = h["sweeper"].get("params") or {}
        args = [f"{k}={v}" for k, v in params.items()] + list(h.get("overrides", {}).get("task") or [])
        batches = BasicSweeper.split_arguments(OverridesParser.create().parse_overrides(args), None)
        return [list(job) for batch in batches for job in batch]
    except Exception:  # noqa: BLE001 - glob sweeps need the config loader; then we cannot know
        return None


def _normalise(df: pd.DataFrame) -> pd.DataFrame:
    """One type a column (parquet needs it): bool, Int64, float or text."""
    for c in df.columns:
        if df[c].dtype != object:
            continue
        vals = [v for v in df[c] if v is not None and not (isinstance(v, float) and math.isnan(v))]
        if not vals:  # e.g. no run has an error: a text column of nulls
            df[c] = pd.Series([None] * len(df), index=df.index, dtype=object)
        elif all(isinstance(v, bool) for v in vals):
            df[c] = df[c].astype("boolean")
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
            df[c] = df[c].astype("Int64")
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            df[c] = df[c].astype("float64")
        else:
            df[c] = df[c].map(lambda v: None if v is None or (isinstance(v, float) and math.isnan(v)) else str(v))
    return df


def _refuse_what_is_no_sweep(sweep_dir: Path, jobs: list[Path]) -> None:
    """InputError for a folder without multirun.yaml whose job folders are not one sweep's: a folder of
    several sweeps (``outputs/multirun/<date>``: each sweep its own multirun.yaml, their runs would be
    merged into one table) or of single runs (``outputs/<date>``: Hydra's own record says mode RUN, their
    runs are no sweep's).  A sweep folder whose multirun.yaml is lost but whose jobs say MULTIRUN is read."""
    sweeps = sorted({p.parent for p in sweep_dir.rglob("multirun.yaml") if p.parent != sweep_dir})
    if sweeps:
        names = ", ".join(p.relative_to(sweep_dir).as_posix() for p in sweeps[:3]) + (", ..." if len(sweeps) > 3 else "")
        raise InputError(sweep_dir, f"not a sweep but a folder of {len(sweeps)} sweep{'s' if len(sweeps) > 1 else ''} "
                                    f"({names}): give one sweep's folder (the one holding multirun.yaml)")

    def mode(job: Path) -> str | None:
        try:
            doc = _load_yaml(job / ".hydra" / "hydra.yaml")
        except (OSError, yaml.YAMLError):
            return None
        m = (doc or {}).get("hydra", {}).get("mode") if isinstance(doc, dict) else None
        return str(m) if m is not None else None

    if jobs and all(mode(j) == "RUN" for j in jobs):
        raise InputError(sweep_dir, f"not a sweep: no multirun.yaml, and its {len(jobs)} run folder"
                                    f"{'s are' if len(jobs) > 1 else ' is'} single runs' (Hydra's mode RUN); a sweep "
                                    "is what run --multirun writes under outputs/multirun/<date>/<time>")


def collect(sweep_dir: str | Path) -> pd.DataFrame:
    """The sweep's table, one row a run (see the module docstring for the columns).

    Robust to a half-written sweep: a job folder without result.json is a row with
    status ``missing``, an unreadable one ``corrupt``; a job that multirun.yaml's
    basic sweep lists but that has no folder is ``not_started`` (its ``job_num`` the number Hydra
    would have given it).  A job folder whose ``.hydra/overrides.yaml`` is unreadable is counted
    ``corrupt`` and stands for multirun.yaml's job of its number (its override columns read from
    there), and the file is named in ``df.attrs["problems"]`` (one line a damaged file, for a
    warning).  ``df.attrs`` also holds ``override_keys`` (the override columns, in order) and
    ``sweep_dir``.

    Raises:
        InputError: ``sweep_dir`` does not exist, is empty, is one run's folder, or holds
            neither multirun.yaml nor a job folder.
    """
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.exists():
        raise InputError(sweep_dir, "no such folder")
    if not sweep_dir.is_dir():
        raise InputError(sweep_dir, "is a file; give the sweep folder (the one holding multirun.yaml)")
    if not any(sweep_dir.iterdir()):
        raise InputError(sweep_dir, "the folder is empty: not a sweep (a sweep folder holds multirun.yaml "
                         "and one folder per job)")
    if (sweep_dir / ".hydra").is_dir() and not (sweep_dir / "multirun.yaml").is_file():
        raise InputError(sweep_dir, "is the folder of a single run, not a sweep (run with --multirun; "
                         "a sweep folder holds multirun.yaml and one folder per job)")
    jobs = job_dirs(sweep_dir)
    expected = _expected_jobs(sweep_dir)
    if not jobs and expected is None:
        raise InputError(sweep_dir, "not a sweep: no multirun.yaml and no job folder (<job>/.hydra/overrides.yaml)")
    if not (sweep_dir / "multirun.yaml").is_file():
        _refuse_what_is_no_sweep(sweep_dir, jobs)
    rows, keys, problems = [], [], []
    read = []
    for job in jobs:
        row, k, lines = _read_job(sweep_dir, job)
        rows.append(row)
        keys += [x for x in k if x not in keys]
        read.append((job, row, lines))
    taken = _match_expected(read, expected or [])
    for job, row, lines in read:
        if lines is not None:
            continue
        # the job's own record of its overrides is damaged: one warning naming the file, and the
        # job's row (not a phantom not_started one) stands for multirun.yaml's job of its number
        where = job / ".hydra" / "overrides.yaml"
        head = f"{where}: unreadable ({row.pop('_bad_overrides')}); job {row['job']} is counted {row['status']}"
        i = row["job_num"]
        if expected is not None and i is not None and i < len(expected) and taken.get(i) is row:
            ov = _parse_overrides(expected[i])
            for key, v in ov.items():
                row.setdefault(key, v)
            keys += [x for x in ov if x not in keys]
            head += ", its overrides read from multirun.yaml"
        problems.append(head)
    for i, lines in enumerate(expected or []):
        if i in taken:
            continue
        # Hydra's basic sweeper numbers its jobs in multirun.yaml's order: the job this would have been
        row = {"job": None, "job_num": i}
        try:
            ov = _parse_overrides(lines)
        except Exception:  # noqa: BLE001
            ov = {}
        row.update(ov)
        keys += [x for x in ov if x not in keys]
        row.update(status=NOT_STARTED, error_type=None, error="no job folder: the job has not started")
        rows.append(row)
    if not rows:
        raise InputError(sweep_dir, "the sweep has no jobs")
    df = pd.DataFrame(rows)
    head = ["job", "job_num", *keys, "status", "error_type", "error"]
    ident = [c for c, _ in _IDENTITY if c not in head] + [c for c in _CHOICES if c not in head]
    for c in head + ident:
        if c not in df.columns:
            df[c] = None
    rest = [c for c in df.columns if c not in head and c not in ident]
    df = _normalise(df[head + ident + rest].copy())
    df.attrs["override_keys"] = list(keys)
    df.attrs["sweep_dir"] = str(sweep_dir)
    df.attrs["problems"] = problems
    return df


def _match_expected(read: list, expected: list[list[str]]) -> dict[int, dict]:
    """{index in multirun.yaml's jobs: the row of the job folder that ran it}.

    A folder whose overrides were read takes the expected job with the same overrides (its own
    number first, when two jobs share overrides); a folder whose overrides.yaml is unreadable
    takes the job of its number, if no folder claimed it.
    """
    taken: dict[int, dict] = {}
    free: dict[tuple, list[int]] = {}
    for i, lines in enumerate(expected):
        free.setdefault(tuple(lines), []).append(i)
    for _, row, lines in read:
        if lines is None:
            continue
        idx = free.get(tuple(lines), [])
        if not idx:
            continue
        i = row["job_num"] if row["job_num"] in idx else idx[0]
        idx.remove(i)
        taken[i] = row
    for _, row, lines in read:
        i = row["job_num"]
        if lines is None and i is not None and 0 <= i < len(expected) and i not in taken:
            taken[i] = row
    return taken


def axial_mean_std(deg) -> tuple[float, float]:
    """Mean and spread of angles that are equal mod 180° (a grasp's closing line: θ and θ + 180° are one).

    ``deg`` : (N,) array-like, degrees; non-finite values are left out.  Returns (mean in
    [0, 180), circular std) in degrees: the angles are doubled onto the circle, averaged as unit
    vectors and halved back, and the std is sqrt(-2 ln R) / 2 of the mean vector's length R.
    An arithmetic mean across the wrap is wrong: 0.06°, 179.99°, 179.99°, 0.01° are four nearly
    equal grasps, not a 90° one.  No finite angle: (nan, nan); angles that cancel (R = 0): (nan, inf).

    >>> m, s = axial_mean_std([0.06, 179.99, 179.99, 0.01])
    >>> round(m, 4), round(s, 3)
    (0.0125, 0.029)
    """
    a = np.asarray(deg, dtype=float).ravel()
    a = a[np.isfinite(a)]
    if not len(a):
        return math.nan, math.nan
    z = np.exp(2j * np.deg2rad(a)).mean()
    r = min(abs(z), 1.0)  # rounding can put R a hair above 1
    if r < 1e-12:
        return math.nan, math.inf
    mean = float(np.rad2deg(np.angle(z)) / 2.0) % 180.0
    return (0.0 if mean >= 180.0 else mean), float(np.rad2deg(math.sqrt(max(-2.0 * math.log(r), 0.0))) / 2.0)


def status_counts(df: pd.DataFrame) -> dict[str, int]:
    """{status: number of rows}, ok first."""
    c = Counter(str(s) for s in df["status"])
    return {k: c[k] for k in sorted(c, key=lambda s: (s != OK, s))}


def swept_keys(df: pd.DataFrame) -> list[str]:
    """The override columns that take more than one value in the table."""
    keys = df.attrs.get("override_keys") or []
    return [k for k in keys if k in df.columns and df[k].dropna().astype(str).nunique() > 1]


def row_outcomes(rows: pd.DataFrame) -> list[str]:
    """:func:`grasp_outcome` of each table row, from its ``execute.*`` columns."""
    cols = [c for c in rows.columns if c.startswith("execute.")]
    return [grasp_outcome({c[len("execute."):]: r[c] for c in cols}) for _, r in rows.iterrows()]


def grasp_counts(df: pd.DataFrame) -> dict[str, int]:
    """{outcome: number of runs} over the runs that ended ok (a failed run has no grasp), in
    the order held, slipped, collided, not executed; outcomes no run had are left out."""
    ok = df[df["status"] == OK] if "status" in df.columns else df.iloc[0:0]
    c = Counter(row_outcomes(ok))
    return {k: c[k] for k in (HELD, SLIPPED, COLLIDED, NOT_EXECUTED) if c[k]}


def write_summary(sweep_dir: str | Path, df: pd.DataFrame) -> tuple[Path, Path]:
    """Write ``summary.parquet`` and ``summary.csv`` into ``sweep_dir``, each atomically."""
    sweep_dir = Path(sweep_dir)
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    pq, csv = sweep_dir / SUMMARY_PARQUET, sweep_dir / SUMMARY_CSV
    write_bytes(pq, buf.getvalue())
    write_text(csv, df.to_csv(index=False))
    return pq, csv
