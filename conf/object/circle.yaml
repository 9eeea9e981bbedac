name: circle
kind: circle
radius_mm: 25.0
height_mm: 138.0
pose: {x_mm: 0.0, y_mm: 0.0, yaw_deg: 0.0}
