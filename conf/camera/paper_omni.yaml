# A 640x480 unified-model camera like the paper's VS-C450N: the grasp plane images to a circle of
# r = fx / xi = 70 px about the centre (docs/accuracy.md: one pixel of that circle is 0.82° of bearing).
name: paper_omni
file: null
image_size: [640, 480]
fx: 66.5
fy: 66.5
cx: 319.5
cy: 239.5
skew: 0.0
D: [0.0, 0.0, 0.0, 0.0]
xi: 0.95
tilt_rpy_deg: [0.0, 0.0, 0.0]
max_elevation_deg: 45.0
min_depression_deg: 80.0
