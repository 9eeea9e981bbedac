# Real or fake hull vertices (softgrasp/stages/edge_filter.py: the rule and the reasoning behind each default).
defaults:
  - pivot_schema
tol_mm: 0.3          # a silhouette line passes through a vertex within this
min_lines: 3         # a fake vertex is touched by 2 lines, a corner by about turn / view spacing
edge_radius_mm: 9.0  # a corner's lines fit no arc rounder than this (the fingertip, execute.tip_radius_mm)
min_span_deg: 35.0   # where the views cannot tell a corner from a fingertip-round arc: the paper's span rule
min_turn_deg: 10.0   # the hull turns at a corner by this and by half its lines' span
anchor_corners: true       # each real corner's lines turned onto their common point (softgrasp/stages/anchor.py)
anchor_max_sigma_deg: 0.3  # ... unless the lines scatter by more than this (deg): then the corners are unsure
