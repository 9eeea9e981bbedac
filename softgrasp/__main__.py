"""Command line: python -m softgrasp <command> [args]  (also the softgrasp script).

Commands:
  run        one pipeline run (a Hydra app: overrides, --multirun, --cfg job, --help)
  calibrate  calibrate an omnidirectional camera from chessboard images
  record     write a dataset from any capture backend
  report     rebuild a sweep's summary table and plots
  bench      time every stage against baselines
  reproduce  the paper's results
  view       serve a recording in the web viewer on 127.0.0.1

python -m softgrasp <command> --help (or python -m softgrasp help <command>) says more about each.
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

__all__ = ["main", "config_dir"]

from softgrasp.compose import config_dir  # noqa: E402  (re-exported: older scripts import it from here)

_COMMANDS = ("run", "calibrate", "record", "report", "bench", "reproduce", "view")
# each command other than run is a module with main(argv) -> exit code
_MODULES = {"calibrate": ".tools.calibrate", "record": ".tools.record", "report": ".sweeps.report",
            "bench": ".tools.bench", "reproduce": ".tools.reproduce", "view": ".tools.view"}


class LogFormatter(logging.Formatter):
    """A log record on the console as the commands print their lines: ``softgrasp: warning: ...``.

    One line a record: a traceback goes to the run's log file only (conf/hydra/job_logging/).
    """

    def format(self, record: logging.LogRecord) -> str:
        return f"softgrasp: {record.levelname.lower()}: {record.getMessage()}"


def _plural(n: int, one: str, many: str) -> str:
    return f"{n} {one if n == 1 else many}"


def _iou_text(m: dict) -> str | None:
    """Each IoU with what it is measured against: "IoU 0.922 vs truth, 0.995 vs exact cones"."""
    parts = []
    if m.get("iou") is not None:
        parts.append(f"{m['iou']:.3f} vs truth")
    if m.get("iou_vs_exact") is not None:
        parts.append(f"{m['iou_vs_exact']:.3f} vs exact cones")
    return "IoU " + ", ".join(parts) if parts else None


def execution_text(ex: dict | None, lift_target_mm: float | None = None) -> str:
    """What the execution did, in words and with result.json's numbers, e.g.

    "held in MuJoCo (object rose 49.9 of the hand's 50 mm, slip 0.67 mm)",
    "slipped in MuJoCo (object rose -46.6 of the hand's 50 mm, slip 92.7 mm, turn 42.1°)",
    "collided on the way down in MuJoCo (...)", "not executed (dry run: the plan is feasible)".
    The word is :func:`softgrasp.sweeps.summary.grasp_outcome`'s (the sweep's count uses it too).
    """
    from softgrasp.sweeps.outcome import COLLIDED, HELD, NOT_EXECUTED, grasp_outcome

    outcome = grasp_outcome(ex)
    if outcome == NOT_EXECUTED:
        reason = (ex or {}).get("reason")
        return f"not executed ({reason})" if reason else "not executed (no execute stage)"
    nums = []
    if ex.get("lift_mm") is not None:
        of = f" of the hand's {lift_target_mm:g}" if lift_target_mm is not None else ""
        nums.append(f"object rose {ex['lift_mm']:.1f}{of} mm")
    if ex.get("slip_mm") is not None:
        nums.append(f"slip {ex['slip_mm']:.{2 if ex['slip_mm'] < 10 else 1}f} mm")
    if outcome != HELD and ex.get("rotation_deg") is not None:
        nums.append(f"turn {ex['rotation_deg']:.1f}°")
    where = f" in {'MuJoCo' if ex.get('backend') == 'mujoco' else ex.get('backend', 'the simulator')}"
    if outcome == COLLIDED:
        head = "collided on the way down" + where + (" (rejected: reject_colliding)"
                                                     if ex.get("rejected_for_collision") else "")
    else:
        head = outcome + where + (", the approach collided" if ex.get("collision_on_descent") else "")
    return head + (f" ({', '.join(nums)})" if nums else "")


def outcome_line(res: dict, lift_target_mm: float | None = None) -> str:
    """The line ``run`` prints: the object, each IoU, the corners, the grasp, and what its execution did."""
    g, m, edges = res.get("grasp"), res.get("metrics") or {}, res.get("edges")
    nb = res.get("nbv") or {}
    parts = [f"{res['object']} n={res['n']}" + (f" ({nb['views_taken']} taken by nbv)" if nb else "")]
    iou = _iou_text(m)
    if iou:
        parts.append(iou)
    if edges:
        parts.append(_plural(int(edges["n_real"]), "real vertex", "real vertices"))
    if g:  # a lab's pipeline may end before a grasp
        grasp = f"grasp θ={g['theta_deg']:.2f}° d={g['d_mm']:.1f} mm α={g['alpha_deg']:.1f}° J={g['J']:.4f}"
        if m.get("grasp_theta_error_deg") is not None:
            grasp += f" (angle error {m['grasp_theta_error_deg']:.2f}°)"
        parts.append(grasp)
    return "softgrasp: " + ", ".join(parts) + ": " + execution_text(res.get("execute"), lift_target_mm)


def _task(cfg) -> dict:
    """The Hydra task: one run into Hydra's output folder."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    from softgrasp.errors import SoftgraspError
    from softgrasp.pipeline import run_pipeline

    from softgrasp.sweeps import signals

    hc = HydraConfig.get()
    single = hc.mode == RunMode.RUN
    run_dir = Path(hc.runtime.output_dir)
    log = logging.getLogger("softgrasp")
    if not signals.installed():  # a job process of its own (a submitit task): SIGTERM cuts the run too
        signals.install("worker")
    try:
        res = run_pipeline(cfg, run_dir, progress=single)  # a bar only on a terminal (run_pipeline)
    except KeyboardInterrupt as e:  # Ctrl-C or SIGTERM (signals.Terminated)
        # result.json already says "interrupted" and run.rrd holds what was logged
        if signals.role() != "main":  # a worker: the launcher gets its result; the sweep's summary lists it
            log.warning("job %s: %s; %s records it", hc.job.num, signals.reason(e), run_dir / "result.json")
            return {"status": "interrupted"}
        print(f"softgrasp: {signals.reason(e)}; {run_dir / 'result.json'} records it", file=sys.stderr)
        if single:
            raise SystemExit(signals.exit_code(e)) from None
        raise  # the basic launcher's sweep stops here: _run writes its summary
    except SoftgraspError as e:
        if single:
            print(f"softgrasp: error: {e}", file=sys.stderr)
            raise SystemExit(2) from None
        # one message: the console handler prints it ("softgrasp: error: job 3: ..."), run.log keeps it
        log.error("job %s: %s", hc.job.num, e)
        return {"status": "failed", "error": str(e)}
    except Exception as e:  # noqa: BLE001 - one bad job must not take a sweep down
        if single:
            raise
        # one line on the console; the traceback goes to the job's run.log
        log.exception("job %s failed: %s: %s", hc.job.num, type(e).__name__, e)
        return {"status": "failed", "error": str(e)}
    ex = cfg.get("execute")
    lift = None if ex is None else ex.get("lift_mm")
    print(outcome_line(res, None if lift is None else float(lift)))
    for note in res["notes"]:
        print(f"softgrasp: note: {note}")
    rec = cfg.get("recording") or {}
    wrote = [run_dir / "result.json"] + ([run_dir / "run.rrd"] if rec.get("enabled", True) else [])
    if rec.get("plots", True) and (run_dir / "plots").is_dir():
        wrote.append(run_dir / "plots")
    print(f"softgrasp: wrote {', '.join(str(w) for w in wrote[:-1])}{' and ' if len(wrote) > 1 else ''}{wrote[-1]}")
    if signals.role() == "main":
        signals.raise_pending()  # a signal while result.json was written: stop now (a worker's skips its next job)
    return {"status": res["status"]}


def _one_line(exc: BaseException) -> str:
    """Hydra's and OmegaConf's multi-line messages as one line."""
    parts = []
    e: BaseException | None = exc
    while e is not None:
        text = str(e).strip()
        if text and text != "None":  # Hydra's parse errors chain a cause that prints as None
            head = text.splitlines()[0].strip()
            if "Available options in" in text:
                opts = []
                for ln in text.split("Available options in", 1)[1].splitlines()[1:]:
                    if not ln.startswith("\t"):
                        break
                    opts.append(ln.strip())
                head += f" (available: {', '.join(opts)})"
            if head not in parts and "$VALUE" not in head:
                parts.append(head)
        e = e.__cause__ or e.__context__
    return ": ".join(parts)


_MULTIRUN_FLAGS = ("-m", "--multirun")


def _sweep_variants(overrides: list[str]) -> list[tuple[str | None, list[str]]]:
    """Single-run override lists that together try every value of every sweep.

    Each sweep override (``k2=0.001,0.01``, ``n=range(8,40,8)``, ``object=glob(*)``)
    is tried value by value with every other sweep at its first value: one
    composition per value, not per job of the Cartesian product.  Returns
    (the ``key=value`` being tried or None for the base, the overrides).
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import ValueType

    parsed = OverridesParser.create().parse_overrides(overrides)
    values: list[list[str]] = []
    for o in parsed:
        key = o.get_key_element()
        if o.is_sweep_override():
            if o.is_interval_sweep() or o.value_type == ValueType.GLOB_CHOICE_SWEEP:
                continue  # a sweeper's search space or a glob of group options: Hydra resolves those
            values.append([f"{key}={v}" for v in o.sweep_string_iterator()])
        else:
            values.append([o.input_line])
    base = [v[0] for v in values if v]
    out: list[tuple[str | None, list[str]]] = [(None, base)]
    for i, vals in enumerate(values):
        for v in vals[1:]:
            out.append((v, base[:i] + [v] + base[i + 1:]))
    return out


def _unreadable(overrides: list[str]) -> str:
    """"override 'n=12,': " for the first override Hydra's parser cannot read on its own (its error names
    the token it expected, not the override: 'n=12,' gave "mismatched input '<EOF>' expecting {...}"), else ""."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    for o in overrides:
        try:
            parser.parse_overrides([o])
        except Exception:  # noqa: BLE001 - this is the one
            return f"override {o!r}: "
    return ""


def _changes_a_value(override: str) -> bool:
    """``key=value`` of a key that is no config group (not ``+key``, ``~key``, ``group=option``)."""
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.types import OverrideType

    from softgrasp.sweeps.compose_cache import override_kind, parse_line

    o = parse_line(override)
    return o.type == OverrideType.CHANGE and override_kind(GlobalHydra.instance().config_loader(), o) == "value"


def _apply_value(base, override: str, scratch: dict) -> None:
    """``override`` (a value: :func:`_changes_a_value`) applied to a copy of the composed ``base``,
    with the call Hydra makes after composing (its errors are Hydra's).  One copy per key (``scratch``:
    key -> copy): a sweep's values of one key are set on it in turn, as each would be on its own copy
    (a value is checked against its key's schema, whatever the key held), so ``yaw=range(0,360)`` costs
    one copy of the config, not 360."""
    import copy

    from hydra._internal.config_loader_impl import ConfigLoaderImpl

    from softgrasp.sweeps.compose_cache import parse_line

    o = parse_line(override)
    cfg = scratch.get(o.key_or_group)
    if cfg is None:
        cfg = scratch[o.key_or_group] = copy.deepcopy(base)
    ConfigLoaderImpl._apply_overrides_to_config([o], cfg)


def _precheck(argv: list[str]) -> None:
    """Compose the config before Hydra does, to refuse bad overrides in one line.

    A single run is composed once; a multirun once per value of each sweep (see
    _sweep_variants), so ``n=6,abc`` is refused before any job starts instead of
    with Hydra's multi-line message.  The first composition includes Hydra's own overrides
    (``hydra/launcher=cores hydra.launcher.n_jobs=0``): a multirun's launcher keys are
    checked against their bounds (:func:`softgrasp.sweeps.launcher_bounds.check_launcher`).
    """
    flags = [a for a in argv if a.startswith("-")]
    multirun = any(a in _MULTIRUN_FLAGS for a in flags)
    if any(a not in _MULTIRUN_FLAGS for a in flags) or any(a.startswith("hydra.searchpath") for a in argv):
        return  # --help, --cfg, extra search paths ... are Hydra's own business
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    def is_hydra(a: str) -> bool:
        return a.startswith("hydra.") or a.startswith("hydra/")

    overrides = [a for a in argv if not a.startswith("-") and not is_hydra(a)]
    hydra_overrides = [a for a in argv if not a.startswith("-") and is_hydra(a)]
    try:
        variants = _sweep_variants(overrides) if multirun else [(None, overrides)]
    except Exception as e:  # noqa: BLE001 - a sweep Hydra's parser cannot read
        print(f"softgrasp: error: {_unreadable(overrides)}{_one_line(e)}", file=sys.stderr)
        raise SystemExit(2) from None
    from softgrasp.errors import ConfigError
    from softgrasp.sweeps.launcher_bounds import check_cluster, check_launcher

    try:
        swept = [o.input_line for o in OverridesParser.create().parse_overrides(hydra_overrides)
                 if o.is_sweep_override()]
    except Exception as e:  # noqa: BLE001 - a Hydra override its parser cannot read
        print(f"softgrasp: error: {_one_line(e)}", file=sys.stderr)
        raise SystemExit(2) from None
    if swept:
        print(f"softgrasp: error: Hydra's own keys cannot be swept ({swept[0]}): one launcher and one sweep folder "
              "run the whole sweep", file=sys.stderr)
        raise SystemExit(2)
    try:
        with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
            base, scratch = None, {}
            for tried, ovs in variants:
                try:
                    if tried is None:  # the base also with Hydra's own overrides: the launcher's keys
                        cfg = compose(config_name="config", overrides=ovs + hydra_overrides, return_hydra_config=True)
                        if multirun:
                            check_launcher(cfg.hydra.get("launcher"))
                            check_cluster(cfg.hydra.get("launcher"))
                        fast = multirun and len(variants) > 2 and os.environ.get("SOFTGRASP_COMPOSE_CACHE", "1") != "0"
                        base = cfg if fast else None  # its hydra node changes nothing a task key's override meets
                    elif base is not None and _changes_a_value(tried):
                        _apply_value(base, tried, scratch)  # what composing with it would do: one composition a sweep
                    else:
                        compose(config_name="config", overrides=ovs)
                except ConfigError as e:
                    print(f"softgrasp: error: {e}", file=sys.stderr)
                    raise SystemExit(2) from None
                except Exception as e:  # noqa: BLE001 - any composition failure is the user's override
                    # (the base holds every sweep's first value: n=abc,12 fails there, as n=12,abc at its abc)
                    where = (f"in the sweep, {tried}: " if tried is not None else "in the sweep: " if multirun
                             else _unreadable(overrides))
                    print(f"softgrasp: error: {where}{_one_line(e)}", file=sys.stderr)
                    raise SystemExit(2) from None
    finally:
        GlobalHydra.instance().clear()


def _option_list() -> str:
    """The config groups and their options, as run --help lists them (schemas left out)."""
    root = Path(config_dir())
    rows = []
    for d in sorted(p for p in root.iterdir() if p.is_dir() and p.name != "hydra"):
        opts = sorted(f.stem for f in d.glob("*.yaml"))
        if opts:
            rows.append(f"  {d.name + ':':<10} {', '.join(opts)}")
    launchers = sorted(f.stem for f in (root / "hydra" / "launcher").glob("*.yaml"))
    rows.append(f"  {'hydra/launcher:':<10} basic (default), {', '.join(launchers)}")
    return "\n".join(rows)


_HELP_FLAGS = ("-h", "--help")


def _run_help(argv: list[str]) -> str:
    """``run --help``: conf/config.yaml's hydra.help template, filled in by softgrasp.

    Hydra's own --help would list every config group of its search path first (seconds of
    composition, thrown away: the template does not show them); this composes once.
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf, open_dict

    overrides = [a for a in argv if not a.startswith("-")]
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
            cfg = compose(config_name="config", overrides=overrides, return_hydra_config=True)
    except Exception as e:  # noqa: BLE001 - any composition failure is the user's override
        print(f"softgrasp: error: {_one_line(e)}", file=sys.stderr)
        raise SystemExit(2) from None
    finally:
        GlobalHydra.instance().clear()
    template = str(cfg.hydra.help.template)
    with open_dict(cfg):
        del cfg["hydra"]
    return template.replace("$CONFIG", OmegaConf.to_yaml(cfg))


def _run(argv: list[str]) -> int:
    import hydra
    from omegaconf import OmegaConf

    from softgrasp.migrate import translate

    from softgrasp.config import register_configs

    register_configs()
    if not OmegaConf.has_resolver("softgrasp_groups"):
        OmegaConf.register_new_resolver("softgrasp_groups", _option_list)
    argv, notes = translate(argv)
    for note in notes:
        print(f"softgrasp: note: {note}", file=sys.stderr)
    if any(a in _HELP_FLAGS for a in argv):
        print(_run_help(argv))
        return 0
    _precheck(argv)
    from softgrasp.sweeps import callback as sweep_callback
    from softgrasp.sweeps import signals

    app = hydra.main(version_base="1.3", config_path=config_dir(), config_name="config")(_task)
    sys.argv = ["softgrasp run", *argv]
    sweep_callback.reset()
    before = signals.install("main")  # SIGTERM ends a run as Ctrl-C does: result.json says interrupted
    try:
        app()
    except KeyboardInterrupt as e:  # a sweep cut in this process (the basic launcher, or a second Ctrl-C)
        sweep_callback.summarise_interrupted(e)
        return signals.exit_code(e)
    finally:
        signals.restore(before)  # main() called from Python (tests) gets its own handlers back
    if signals.seen() is not None:  # the cores launcher's sweep ended early, its summary written
        return signals.exit_code(signals.seen())
    outcome = sweep_callback.last_outcome()  # set by the callback at the end of a multirun
    if outcome is not None and (outcome.all_failed or outcome.error):
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code.

    No arguments: the usage on stderr, exit 2.  ``--help`` / ``-h`` / ``help``: the usage on
    stdout, exit 0; ``help <command>`` is ``<command> --help``.  Output piped into a reader that stops
    early (``| head``) ends quietly with 141, as a shell's own commands do (the ``softgrasp`` script calls
    this directly, not through ``python -m``).
    """
    try:
        return _main(argv)
    except BrokenPipeError:  # Python's documented recipe: no traceback, stdout sent nowhere for the exit
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):  # a stdout with no file behind it (a test's capture)
            pass
        return 141


def _main(argv: list[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    if argv[0] == "help" and len(argv) > 1:
        if argv[1] not in _COMMANDS:  # (help frob: the usage and exit 0 had read as if frob existed)
            print(f"softgrasp: error: help: unknown command {argv[1]!r}; commands: {', '.join(_COMMANDS)}",
                  file=sys.stderr)
            return 2
        argv = [argv[1], "--help"]
    if argv[0] in ("-h", "--help", "help"):
        print(__doc__.strip())
        return 0
    cmd, rest = argv[0], argv[1:]
    if cmd == "run":
        return _run(rest)
    if cmd in _COMMANDS:
        import importlib

        module = importlib.import_module(_MODULES[cmd], __package__)
        try:
            return int(module.main(rest) or 0)
        except SystemExit as e:  # argparse's --help and usage errors exit: the same code, returned
            return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    print(f"softgrasp: error: unknown command {cmd!r}; commands: {', '.join(_COMMANDS)}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
