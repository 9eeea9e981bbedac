"""A sweep's job configs composed once per choice of config groups, not once per job.

Hydra composes every job's config from scratch twice: in the launching process, to check the
batch before any job starts (``Sweeper.validate_batch_is_legal``, serially), and again in the
worker that runs it (``load_sweep_config``).  With softgrasp's 17 config groups and their
schemas a composition costs ~0.25 s on this machine: more than a whole ``recording=off`` run's
planning, and in a sweep of 200 jobs 50 s before the first one starts.

Most of a study's overrides are values (``k2=0.01``, ``seed=3``, ``object.pose.yaw_deg=17``),
which change no defaults list.  So :func:`load_sweep_config` composes the config of the job's
*group* overrides (``object=frustum``, ``noise=paper``, any ``hydra...`` override) once per
process and applies the value overrides to a copy exactly as Hydra applies them after
composing (``ConfigLoaderImpl._apply_overrides_to_config``, the same call), then sets what Hydra
derives from the override list (``hydra.overrides.task``, ``hydra.job.override_dirname``).  The
result is the config Hydra composes (tests/test_sweep_speed.py compares them key for key); a
job whose overrides are all groups, or that the fast path cannot take, is composed by Hydra.

The launching process's batch check (:func:`validate_batch_is_legal`) needs no config per job,
only to know that each job's overrides apply: it applies each distinct value line once, to one
scratch copy per choice of groups, so a sweep of thousands of jobs is checked in the time of its
distinct lines (a job per 40 ms before: 80 s before the first of 2 000 jobs started).  A line that
fails there is checked again the way Hydra checks it, on its job alone, so the error is Hydra's.
"""

from __future__ import annotations

import copy
import functools
import os
from collections import OrderedDict
from typing import Any, Sequence

from hydra._internal.config_loader_impl import ConfigLoaderImpl, get_overrides_dirname
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import OverrideType
from hydra.plugins.sweeper import Sweeper
from omegaconf import OmegaConf, open_dict

__all__ = ["install", "load_sweep_config", "override_kind", "parse_line", "validate_batch_is_legal"]

_ORIGINAL = ConfigLoaderImpl.load_sweep_config
_ORIGINAL_VALIDATE = Sweeper.validate_batch_is_legal
_BASES: "OrderedDict[tuple, Any]" = OrderedDict()
_MAX_BASES = 16
_PARSER = None


def _parser() -> OverridesParser:
    global _PARSER
    if _PARSER is None:
        _PARSER = OverridesParser.create()
    return _PARSER


@functools.lru_cache(maxsize=4096)
def parse_line(line: str):
    """One override line, parsed by Hydra's grammar; cached (a sweep's jobs repeat the same few lines, and
    the grammar takes ~0.6 ms a line; the sweep summary reads every job's).  The Override is only read
    after (its key, value, input line)."""
    return _parser().parse_overrides([line])[0]


def override_kind(loader: ConfigLoaderImpl, o) -> str:
    """"group" (a choice of the defaults list, or Hydra's own), "value" (set or add a key of the task's
    config), or "other" (a delete, a sweep, a package: Hydra's own path)."""
    if o.is_sweep_override() or o.package is not None:
        return "other"
    if o.is_hydra_override():
        return "group"
    key = o.key_or_group
    if loader.repository.group_exists(key) or loader.repository.group_exists(key.replace(".", "/")):
        return "group"
    return "other" if o.is_delete() else "value"


def _order_free(values) -> bool:
    """Hydra applies the value overrides in command-line order (after the groups, whatever their place);
    applied to the groups' cached composition they give the same config only when no key is set twice
    and none lies inside another (``+a={x: 1} a.x=2``)."""
    keys = sorted(o.key_or_group for o in values)
    return all(not (b == a or b.startswith(a + ".")) for a, b in zip(keys, keys[1:]))


def _split(loader: ConfigLoaderImpl, master_config, sweep_overrides: Sequence[str]):
    """(the cache key of the job's groups, its group lines, its value overrides, all its parsed overrides), or
    None where the fast path cannot take the job (a line Hydra's grammar refuses, a delete, a key set twice ...)."""
    try:
        parsed = [parse_line(str(line)) for line in sweep_overrides]
    except Exception:  # let Hydra say what is wrong with it, as it would
        return None
    kinds = [override_kind(loader, o) for o in parsed]
    values = [o for o, k in zip(parsed, kinds) if k == "value"]
    if not values or "other" in kinds or not _order_free(values):
        return None
    groups = [o.input_line for o, k in zip(parsed, kinds) if k == "group"]
    # not the objects' ids: a worker is handed a new unpickled loader and master config with every job
    key = (str(loader.get_search_path()), os.getcwd(), str(master_config.hydra.job.config_name),
           tuple(OmegaConf.to_container(master_config.hydra.overrides.hydra)), tuple(groups))
    return key, groups, values, parsed


def _base(loader: ConfigLoaderImpl, master_config, key: tuple, groups: list[str]):
    """The composition of a job's groups, from this process's cache (composed by Hydra the first time)."""
    base = _BASES.get(key)
    if base is None:
        base = _ORIGINAL(loader, master_config, groups)
        _BASES[key] = base
        while len(_BASES) > _MAX_BASES:
            _BASES.popitem(last=False)
    _BASES.move_to_end(key)
    return base


def load_sweep_config(self: ConfigLoaderImpl, master_config, sweep_overrides: Sequence[str]):
    """``ConfigLoaderImpl.load_sweep_config``, with the composition of the group overrides cached."""
    split = _split(self, master_config, sweep_overrides)
    if split is None:
        return _ORIGINAL(self, master_config, list(sweep_overrides))
    key, groups, values, parsed = split
    cfg = copy.deepcopy(_base(self, master_config, key, groups))
    ConfigLoaderImpl._apply_overrides_to_config(values, cfg)  # what Hydra does after composing (struct on)
    app = [o for o in parsed if not o.is_hydra_override()]
    with open_dict(cfg.hydra):
        cfg.hydra.overrides.task = [o.input_line for o in app]
        jc = cfg.hydra.job.config.override_dirname
        cfg.hydra.job.override_dirname = get_overrides_dirname(overrides=app, kv_sep=jc.kv_sep, item_sep=jc.item_sep,
                                                               exclude_keys=jc.exclude_keys)
    OmegaConf.copy_cache(from_config=master_config, to_config=cfg)
    return cfg


class _Scratch:
    """One choice of groups in the batch check: a copy of its composition that every distinct value line of
    the batch is applied to once (``lines``), and the keys those lines set (``keys``)."""

    def __init__(self, base) -> None:
        self.cfg = copy.deepcopy(base)
        self.lines: set[str] = set()
        self.keys: set[str] = set()


def _nested(a: str, b: str) -> bool:
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def validate_batch_is_legal(self: Sweeper, batch: Sequence[Sequence[str]]) -> None:
    """``Sweeper.validate_batch_is_legal``: every job of ``batch`` composes, or Hydra's error for the first
    that does not; each distinct value line applied once per choice of groups instead of a whole
    composition per job.

    A line sets one key.  Applied to a scratch copy that earlier lines (other jobs' values) have set, it
    meets the schema it would meet on a fresh copy, as long as no other key of the scratch lies inside
    its key or around it (``a={x: 1}`` and ``a.x=2``) and the line only changes a key (``+key`` adds and
    would clash with another job's add): jobs with such lines, and any the fast path cannot take, are
    composed as Hydra does, one by one.  A line that fails on the scratch is checked again on its own job
    the way Hydra checks it, so a failure is always Hydra's own message, and a scratch copy a failure may
    have left half-changed is started again."""
    loader = self.hydra_context.config_loader if getattr(self, "hydra_context", None) is not None \
        else self.config_loader  # as Hydra's own
    master = self.config
    scratch: dict[tuple, _Scratch] = {}
    for overrides in batch:
        split = _split(loader, master, overrides)
        if split is not None and all(o.type == OverrideType.CHANGE for o in split[2]):
            key, groups, values, _ = split
            sc = scratch.get(key)
            if sc is None:
                sc = scratch[key] = _Scratch(_base(loader, master, key, groups))
            new = [o for o in values if o.input_line not in sc.lines]
            if all(o.key_or_group in sc.keys or not any(_nested(o.key_or_group, k) for k in sc.keys) for o in new):
                try:
                    ConfigLoaderImpl._apply_overrides_to_config(new, sc.cfg)
                except Exception:  # noqa: BLE001 - say it as Hydra says it, on this job alone
                    scratch.pop(key)
                    _ORIGINAL(loader, master, list(overrides))
                    continue
                sc.lines.update(o.input_line for o in new)
                sc.keys.update(o.key_or_group for o in new)
                continue
        loader.load_sweep_config(master_config=master, sweep_overrides=list(overrides))


def install() -> None:
    """Put :func:`load_sweep_config` and :func:`validate_batch_is_legal` in place of Hydra's in this
    process (idempotent).  ``SOFTGRASP_COMPOSE_CACHE=0`` leaves Hydra's (the bench's "before" sweep)."""
    if os.environ.get("SOFTGRASP_COMPOSE_CACHE", "1") == "0":
        return
    ConfigLoaderImpl.load_sweep_config = load_sweep_config
    Sweeper.validate_batch_is_legal = validate_batch_is_legal
