# Each used view's silhouette cone: the scan's two pixels lifted to world half-lines (softgrasp/stages/cones.py).
defaults:
  - silhouette_schema
