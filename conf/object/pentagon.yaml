# A regular pentagon of circumradius 30 mm.
name: pentagon
kind: polygon
vertices_mm: [[30.0, 0.0], [9.2705, 28.5317], [-24.2705, 17.6336], [-24.2705, -17.6336], [9.2705, -28.5317]]
height_mm: 138.0
pose: {x_mm: 0.0, y_mm: 0.0, yaw_deg: 0.0}
