# The criterion alone, on the exact shape: the object's true cross-section stands in for capture and
# perception (its true corners real), then the grasp, its execution and the metrics.
name: oracle
stages: [oracle, grasp, execute, metrics]
