# A square frustum (issue 15): a 60 mm square base, half as wide at the top, 120 mm tall; each face
# leans inward by atan(15/120) = 7.1°. The section at height z is vertices_mm scaled by
# 1 - (1 - top_scale)·z/height_mm about the local origin, then turned by yaw and moved (DESIGN §9).
# Any base: object.vertices_mm=...; a round one: object.vertices_mm=null object.radius_mm=30.
name: frustum
kind: frustum
vertices_mm: [[-30.0, -30.0], [30.0, -30.0], [30.0, 30.0], [-30.0, 30.0]]
top_scale: 0.5
height_mm: 120.0
pose: {x_mm: 12.0, y_mm: -7.0, yaw_deg: 21.0}
