# Plan the approach and check it; move nothing (softgrasp/stages/execute/dryrun.py). mm.
defaults:
  - dryrun_schema
tip_radius_mm: 9.0
open_margin_mm: 15.0
clearance_mm: 30.0
lift_mm: 50.0
max_aperture_mm: 150.0
