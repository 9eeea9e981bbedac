# An object colour model (softgrasp/stages/segment/color.py): a Gaussian in Lab, from color_bgr (elongated along
# the object's shading) or, with color_bgr: null, learned from the largest saturated blob of the first view.
# The score is the BGR projection onto the background -> object colour direction: linear in coverage.
defaults:
  - color_schema
color_bgr: null          # [B, G, R] of the object; null: learn it from the first view
spread_lab: 8.0          # Lab spread across the shading line (added to a learned covariance)
shade_range: [0.35, 1.05]  # the object's faces are this fraction of color_bgr (Lambertian shading)
max_mahalanobis: 3.0     # the object's core
learn_chroma: 30.0       # learning: saturated pixels (Lab chroma above this) are candidates
ring_px: 6               # the background's typical colour: median of a ring this wide around the core
edge_px: 2               # mixed pixels this close to the core and above the 50 % score are object
open_px: 1               # opening radius (salt)
close_px: 1              # closing radius (pepper)
min_area_px: 30          # smaller 8-connected blobs are noise
