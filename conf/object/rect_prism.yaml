# The paper's rectangular prism: depth 33 mm, width 67 mm, height 138 mm (width along local x).
name: rect_prism
kind: polygon
vertices_mm: [[-33.5, -16.5], [33.5, -16.5], [33.5, 16.5], [-33.5, 16.5]]
height_mm: 138.0
pose: {x_mm: 0.0, y_mm: 0.0, yaw_deg: 0.0}
