"""Old override names (before the stage redesign) translated to today's, each with a one-line note.

=====================================  ==================================
old                                    new
=====================================  ==================================
perception=camera | oracle             pipeline=camera | oracle
perception.segment.<key>               segment.<key>
perception.scan.method=<m>             scan=<m>
perception.scan.<key>                  scan.<key>
perception.edges.<key>                 edges.<key>
execute.backend=<b>                    execute=<b>
execute.extra.<key>                    execute.<key>
=====================================  ==================================

Sweeps translate the same way (``perception.scan.method=coverage,binary`` is
``scan=coverage,binary``).  An old run's ``.hydra/overrides.yaml`` re-runs through this; its
``.hydra/config.yaml`` does not (it holds the old tree): docs/extending.md says how.
"""

from __future__ import annotations

import re

__all__ = ["translate"]

_RULES: list[tuple[re.Pattern, str]] = [
    (re.compile(r"^perception$"), "pipeline"),
    (re.compile(r"^perception\.scan\.method$"), "scan"),
    (re.compile(r"^perception\.(segment|scan|edges)\.(.+)$"), r"\1.\2"),
    (re.compile(r"^execute\.backend$"), "execute"),
    (re.compile(r"^execute\.extra\.(.+)$"), r"execute.\1"),
]
_PREFIX = re.compile(r"^(\+\+|\+|~)?")


def translate(overrides: list[str]) -> tuple[list[str], list[str]]:
    """(today's overrides, one note per translated one).  Overrides that are not old names pass."""
    out, notes = [], []
    for ov in overrides:
        if ov.startswith("-") or "=" not in ov and not ov.startswith("~"):
            out.append(ov)
            continue
        prefix = _PREFIX.match(ov).group(0)
        key, eq, value = ov[len(prefix):].partition("=")
        new_key = key
        for pat, rep in _RULES:
            if pat.match(key):
                new_key = pat.sub(rep, key)
                break
        if new_key == key:
            out.append(ov)
            continue
        if prefix in ("+", "++") and "." not in new_key:  # a group choice is never "added"
            prefix = ""
        new = f"{prefix}{new_key}{eq}{value}"
        out.append(new)
        notes.append(f"'{ov}' is now spelt '{new}' (the old name still works, for now)")
    return out, notes
