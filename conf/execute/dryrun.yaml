# Plan the approach and check it; move nothing.
name: dryrun
backend: dryrun
open_margin_mm: 15.0
tip_radius_mm: 9.0
clearance_mm: 30.0
