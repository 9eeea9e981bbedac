"""What a run's grasp did, in one word: the words of the sweep table and of a run's printed line.

Its own module, without pandas: a sweep worker prints every run's outcome, and importing the
table's module (pandas) cost each worker ~0.3 s.
"""

from __future__ import annotations

__all__ = ["HELD", "SLIPPED", "COLLIDED", "NOT_EXECUTED", "grasp_outcome", "flag"]

#: what a run's grasp did (:func:`grasp_outcome`)
HELD, SLIPPED, COLLIDED, NOT_EXECUTED = "held", "slipped", "collided", "not executed"


def flag(v) -> bool:
    """A flag of result.json or of the table: False for a missing value (None, NaN, pandas.NA) or an
    array-like (not a flag)."""
    if v is None:
        return False
    try:
        if v != v:  # NaN
            return False
        return bool(v)
    except (TypeError, ValueError):  # pandas.NA ("ambiguous"), an array
        return False


def grasp_outcome(execute) -> str:
    """What the grasp of one run did, from its ``execute`` block (result.json's, or a table
    row's ``execute.*`` columns with the prefix dropped):

    ``held`` (simulated, and the execution's ``success``), ``collided`` (simulated, not
    held, and the hand touched the object or the table on the way down), ``slipped`` (simulated
    and not held otherwise: the object dropped, slid or turned in the fingers), ``not executed``
    (a dry run, a capture without the true shape for the simulator, no execute stage).
    """
    if not execute or not flag(execute.get("simulated")):
        return NOT_EXECUTED
    if flag(execute.get("success")):
        return HELD
    if flag(execute.get("collision_on_descent")) or flag(execute.get("rejected_for_collision")):
        return COLLIDED
    return SLIPPED
