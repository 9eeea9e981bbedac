# Semi-axes a (local x) and b (local y), mm.
name: ellipse
kind: ellipse
axes_mm: [30.0, 20.0]
height_mm: 138.0
pose: {x_mm: 0.0, y_mm: 0.0, yaw_deg: 0.0}
