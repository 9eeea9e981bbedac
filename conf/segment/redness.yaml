# The paper's segmentation (softgrasp/stages/segment/redness.py): redness R - (G+B)/2 above a threshold,
# opening, closing, small-blob removal; the score stays the continuous redness.
defaults:
  - redness_schema
red_threshold: 40.0   # 8-bit levels
open_px: 1            # opening radius (salt)
close_px: 1           # closing radius (pepper)
min_area_px: 30       # smaller 8-connected blobs are noise
