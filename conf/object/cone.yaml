# A round cone (issue 15): radius 35 mm at the table, to a point at 120 mm (faces lean by 16.3°).
name: cone
kind: cone
radius_mm: 35.0
height_mm: 120.0
pose: {x_mm: 8.0, y_mm: -5.0, yaw_deg: 0.0}
