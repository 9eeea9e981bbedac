# A frustum whose faces lean differently (issue 15.6, scripts/lean_experiment.py): a 50.9 × 50 mm
# rectangle scaled to top_scale about a local origin on one long side (y = 0), so the face there is
# vertical, the face across from it (50 mm away) leans by atan((1 − 0.356922)·50/120) = 15.0°, and
# the two short faces (25.45 mm from the origin) by atan((1 − 0.356922)·25.45/120) = 7.8°.
# Across y (d 50 mm, one face leaning 15°) is the shorter grasp; across x (d 50.9 mm, 7.8° at both
# contacts) the one with the smaller lean: the lean term (grasp.lean) moves the choice from the first
# to the second (on every seed at k2=0.02; at the default k2=0.01 on 3 of 10, the hulls' bulges
# moving d/scale and the leans as much as the lean term does). 0.0764 kg at 500 kg/m³.
name: frustum_lean
kind: frustum
vertices_mm: [[-25.45, 0.0], [25.45, 0.0], [25.45, 50.0], [-25.45, 50.0]]
top_scale: 0.356922
height_mm: 120.0
pose: {x_mm: 10.0, y_mm: -5.0, yaw_deg: 30.0}
