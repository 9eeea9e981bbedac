# The paper's half-cylindrical column: radius 18 mm, height 138 mm; the flat face on local y = 0,
# the local origin at the centre of the full circle.
name: half_cylinder
kind: half_disk
radius_mm: 18.0
height_mm: 138.0
pose: {x_mm: 0.0, y_mm: 0.0, yaw_deg: 0.0}
