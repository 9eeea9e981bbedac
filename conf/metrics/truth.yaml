# The run against the truth, when it is known (softgrasp/stages/evaluate.py).
defaults:
  - truth_schema
corner_tol_mm: 1.0   # a hull vertex within this of a true corner is that corner
