# Fail a hull the views do not support, in one line saying what was seen (softgrasp/stages/checks.py).
defaults:
  - views_schema
min_used_fraction: 0.5      # at least this share of the views taken must give a silhouette
hull_inside_cameras: true   # cameras that surround a region must see the object inside it
max_edge_gap_deg: 1.5       # a silhouette ray farther than this from the hull disagrees with the other views
max_gap_fraction: 0.1       # more than this share of the rays disagreeing fails the run
low_contrast: 20.0          # an edge placed where object and background differ by less than this (score units) is noted
min_arc_px: 4.0             # an object spanning fewer pixels of the scan circle (the views' median) is noted
drop_views: 1               # at most this many views are left out, each the one without which every other edge agrees (0: none)
