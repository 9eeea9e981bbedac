# The scan circle (softgrasp/stages/scan/): edges placed by integrating each pixel's object coverage (colour unmixing): the default.
defaults:
  - coverage_schema
samples: 4096          # points on the scan curve (0.09 deg apart)
window_px: 1.6         # half-width over which coverage is integrated
level_px: [1.6, 3.0]   # where the object / background colours are read
median_level_px: [1.0, 2.0]  # ... by the pixel rows without each pixel's background (redness, color): nearer, fewer stripes between (docs/method.md); null: level_px
merge_gap_deg: 1.0     # arcs closer than this are one
min_arc_deg: 0.5       # arcs narrower than this are noise
row_window_px: 1.0     # px: each row's crossing summed again that close to its first estimate, for rows read against the colours beside the edge (redness, color); null: the whole row (docs/method.md)
background_row_window_px: 1.0    # px: the same for rows read against each pixel's own background (segment=background) ...
background_row_window_contrast: 30.0  # ... whose colours are this close in hue (levels: |B| sin θ); null: every such row (docs/method.md)
