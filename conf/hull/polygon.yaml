# The visual hull: the intersection of the silhouette wedges, a convex polygon (softgrasp/stages/hull.py).
defaults:
  - polygon_schema
