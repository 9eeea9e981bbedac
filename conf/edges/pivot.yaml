# Real or fake hull vertices (softgrasp/stages/edge_filter.py: the reasoning behind each default).
defaults:
  - pivot_schema
tol_mm: 0.3          # a silhouette line passes through a vertex within this
min_lines: 3         # a fake vertex is touched by 2 lines, a corner by many
min_span_deg: 35.0   # the lines through a corner turn by its exterior angle
min_turn_deg: 15.0   # ... and so does the hull there
