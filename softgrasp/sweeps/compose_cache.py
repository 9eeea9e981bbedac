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
"""

from __future__ import annotations

import copy
import functools
import os
from collections import OrderedDict
from typing import Any, Sequence

from hydra._internal.config_loader_impl import ConfigLoaderImpl, get_overrides_dirname
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf, open_dict

__all__ = ["install", "load_sweep_config", "override_kind", "parse_line"]

_ORIGINAL = ConfigLoaderImpl.load_sweep_config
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


def load_sweep_config(self: ConfigLoaderImpl, master_config, sweep_overrides: Sequence[str]):
    """``ConfigLoaderImpl.load_sweep_config``, with the composition of the group overrides cached."""
    try:
        parsed = [parse_line(str(line)) for line in sweep_overrides]
    except Exception:  # let Hydra say what is wrong with it, as it would
        return _ORIGINAL(self, master_config, list(sweep_overrides))
    kinds = [override_kind(self, o) for o in parsed]
    values = [o for o, k in zip(parsed, kinds) if k == "value"]
    if not values or "other" in kinds or not _order_free(values):
        return _ORIGINAL(self, master_config, list(sweep_overrides))
    groups = [o.input_line for o, k in zip(parsed, kinds) if k == "group"]
    # not the objects' ids: a worker is handed a new unpickled loader and master config with every job
    key = (str(self.get_search_path()), os.getcwd(), str(master_config.hydra.job.config_name),
           tuple(OmegaConf.to_container(master_config.hydra.overrides.hydra)), tuple(groups))
    base = _BASES.get(key)
    if base is None:
        base = _ORIGINAL(self, master_config, groups)
        _BASES[key] = base
        while len(_BASES) > _MAX_BASES:
            _BASES.popitem(last=False)
    _BASES.move_to_end(key)
    cfg = copy.deepcopy(base)
    ConfigLoaderImpl._apply_overrides_to_config(values, cfg)  # what Hydra does after composing (struct on)
    app = [o for o in parsed if not o.is_hydra_override()]
    with open_dict(cfg.hydra):
        cfg.hydra.overrides.task = [o.input_line for o in app]
        jc = cfg.hydra.job.config.override_dirname
        cfg.hydra.job.override_dirname = get_overrides_dirname(overrides=app, kv_sep=jc.kv_sep, item_sep=jc.item_sep,
                                                               exclude_keys=jc.exclude_keys)
    OmegaConf.copy_cache(from_config=master_config, to_config=cfg)
    return cfg


def install() -> None:
    """Put :func:`load_sweep_config` in place of Hydra's in this process (idempotent).
    ``SOFTGRASP_COMPOSE_CACHE=0`` leaves Hydra's (the bench's "before" sweep)."""
    if os.environ.get("SOFTGRASP_COMPOSE_CACHE", "1") == "0":
        return
    ConfigLoaderImpl.load_sweep_config = load_sweep_config
