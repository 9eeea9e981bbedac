# The paper's rectangular prism: depth 33 mm, width 67 mm, height 138 mm (width along local x).
# Off the camera circle's centre by default (the pose of the README's accuracy tables): centred, the
# rectangle's four-fold symmetry makes the 36 views alike and hides what an off-centre object shows
# (bearing biases, one side nearer the cameras). object.pose.x_mm=0 object.pose.y_mm=0 object.pose.yaw_deg=0
# centres it.
name: rect_prism
kind: polygon
vertices_mm: [[-33.5, -16.5], [33.5, -16.5], [33.5, 16.5], [-33.5, 16.5]]
height_mm: 138.0
pose: {x_mm: 13.0, y_mm: -8.0, yaw_deg: 17.0}
