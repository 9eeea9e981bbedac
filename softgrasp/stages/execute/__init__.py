"""Execute stages: the chosen grasp in, ``Execution`` out (config group ``execute``).

``execute=dryrun`` plans the motion and checks it; ``execute=mujoco`` also runs it in MuJoCo on
the true object.  Both plan with :func:`~softgrasp.stages.execute.plan.plan_grasp`.
"""

from softgrasp.stages.execute.plan import Execution, GraspPlan, plan_grasp

__all__ = ["Execution", "GraspPlan", "plan_grasp"]
