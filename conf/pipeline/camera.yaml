# The paper's pipeline: capture, then per view segment -> scan -> cones, then the hull, a check that the
# views support it, the real/fake
# vertex decision, the grasp criterion, its execution and (with a known truth) the metrics.
# Each entry is a config key naming a stage node (a class built from its _target_), or an inline
# node {_target_: mylab.MyStage, ...}; view stages (segment, scan, cones) run once per view.
name: camera
stages: [capture, segment, scan, cones, hull, checks, edges, grasp, execute, metrics]
