"""Compose the run config outside Hydra's app: one helper for the commands and the tests."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Sequence

__all__ = ["config_dir", "compose_config"]


def config_dir() -> str:
    """Absolute path of the Hydra config folder: shipped in the wheel, or the checkout's conf/."""
    here = Path(__file__).resolve().parent
    for cand in (here / "conf", here.parent / "conf"):
        if (cand / "config.yaml").is_file():
            return str(cand)
    raise SystemExit("softgrasp: error: cannot find the config folder 'conf/' (broken install?)")


def compose_config(overrides: Sequence[str] = ()):
    """The run config for ``overrides``, exactly as ``python -m softgrasp run <overrides>`` composes it
    (old key names are translated as the command line does, with the same note)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from softgrasp.config import register_configs
    from softgrasp.migrate import translate

    register_configs()
    overrides, notes = translate(list(overrides))
    for note in notes:
        print(f"softgrasp: note: {note}", file=sys.stderr)
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
            return compose(config_name="config", overrides=list(overrides))
    finally:
        GlobalHydra.instance().clear()
