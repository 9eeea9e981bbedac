# The paper's circular column: radius 18 mm, height 138 mm.
name: circle_column
kind: circle
radius_mm: 18.0
height_mm: 138.0
pose: {x_mm: 0.0, y_mm: 0.0, yaw_deg: 0.0}
