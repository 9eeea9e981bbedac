# A triangle mesh from a Wavefront OBJ file (issue 15): object.file=<path.obj>, in mm, z up, in the
# object's frame; turned by pose.yaw_deg, moved to (x, y) and set down on the table (its lowest point at
# z = 0); its height is its own (height_mm is not read). Convex, or given as its convex parts, one OBJ
# group (o/g line) each (docs/method.md "Meshes"). A shipped name is found in softgrasp/meshes/:
# twisted_hex.obj, a hexagon at the table and a smaller one turned by 30° at 100 mm, and their hull;
# step_block.obj, a 70 x 40 x 50 mm base with a 35 x 40 x 60 mm block on its +x half (two parts).
name: mesh
kind: mesh
file: twisted_hex.obj
pose: {x_mm: 6.0, y_mm: -4.0, yaw_deg: 10.0}
