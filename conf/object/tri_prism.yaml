# The paper's triangular prism: right isosceles, legs 67 mm, height 138 mm; local origin at the centroid,
# the right angle at local (-22.33, -22.33).
name: tri_prism
kind: polygon
vertices_mm: [[-22.3333333, -22.3333333], [44.6666667, -22.3333333], [-22.3333333, 44.6666667]]
height_mm: 138.0
pose: {x_mm: 0.0, y_mm: 0.0, yaw_deg: 0.0}
