# Fail a hull the views do not support, in one line saying what was seen (softgrasp/stages/checks.py).
defaults:
  - views_schema
min_used_fraction: 0.5      # at least this share of the views taken must give a silhouette
hull_inside_cameras: true   # cameras that surround a region must see the object inside it
