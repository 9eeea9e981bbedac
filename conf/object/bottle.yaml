# A bottle (issue 15): a surface of revolution, radius linear in z between the knots [z, r] (mm).
# Body r 32 mm up to 90 mm, a shoulder (a quarter-cosine from 32 to 12 mm over 90..130 mm, written as
# knots every 5 mm), a neck r 12 mm up to 180 mm.
name: bottle
kind: bottle
profile_mm: [[0.0, 32.0], [90.0, 32.0], [95.0, 31.24], [100.0, 29.07], [105.0, 25.83], [110.0, 22.0],
             [115.0, 18.17], [120.0, 14.93], [125.0, 12.76], [130.0, 12.0], [180.0, 12.0]]
height_mm: 180.0
pose: {x_mm: -9.0, y_mm: 6.0, yaw_deg: 0.0}
