# Any simple polygon: object.vertices_mm='[[0,0],[50,0],[25,40]]' (local frame, mm; yaw turns it
# about the local origin, then it is moved to (x, y)). Non-convex polygons render exactly; their
# concavities cannot show in a visual hull.
name: polygon
kind: polygon
vertices_mm: [[-25.0, -20.0], [30.0, -15.0], [20.0, 25.0], [-20.0, 20.0]]
height_mm: 138.0
pose: {x_mm: 0.0, y_mm: 0.0, yaw_deg: 0.0}
