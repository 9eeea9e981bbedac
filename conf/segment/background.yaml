# Background difference (softgrasp/stages/segment/background.py): |I - B'| against the empty scene at the
# same pose (view.background), B' the background after a per-channel gain/offset fitted far from the object;
# object where the difference averaged over a small box exceeds k_sigma times its noise; cast shadows left out with shadow=true (off: safer, see the doc); then the redness stage's noise elimination.
# Needs a background per view: a dataset's background column, or capture.backgrounds=true in the simulator.
defaults:
  - background_schema
k_sigma: 6.0            # object: the difference, averaged over smooth_px, above k·σ (σ: MAD of that, far from the object)
smooth_px: 1            # the mask is found on I - B' averaged over a (2r+1)² box (3x3): keeps faint faces, averages
                        # out JPEG ringing; 0: per pixel
k_sigma_pixel: 3.0      # ... and each pixel of the mask differs by more than this many σ (no growth beside an edge)
sigma_floor: 1.0        # levels: σ is at least this (8-bit rounding)
rough_levels: 25.0      # first object mask, for choosing the pixels of the exposure match
far_px: 12              # the exposure match uses pixels this far from it
shadow: false           # true: darkenings along the background's own colour are shadows, not object (see the doc)
shadow_min_ratio: 0.35  # a shadow keeps at least this fraction of the brightness
shadow_chroma: 0.2      # chromatic change a shadow may carry, relative to min(its darkening, its brightness)
open_px: 1              # opening radius (salt)
close_px: 1             # closing radius (pepper)
min_area_px: 30         # smaller 8-connected blobs are noise
fill_holes_px: 400      # enclosed holes up to this area are filled (a highlight matching the background); 0: off
max_changed_fraction: 0.5  # a background differing from the view over more of the image's lit part is refused
                           # (another pose's? re-record it); 1: no check
