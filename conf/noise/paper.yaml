# What the paper's rig plausibly had, and from which figure:
#  - pixel noise σ 2 levels: an 8-bit analogue CCD (Watec WAT-250C) at normal light;
#  - blur σ 0.5 px: the mirror and lens at 640x480;
#  - salt-and-pepper 0.02 %: dropouts of an analogue frame grabber;
#  - arm pose σ 0.05 mm (z 0.05 mm), yaw σ 0.01°: the PA-10 repeats to about ±0.1 mm (≈ 2σ);
#  - calibrated centre σ 0.05 px, ξ σ 0.002: a good omnidirectional calibration (RMS ≈ 0.1-0.2 px
#    over many corners pins the centre to a few hundredths of a pixel).
name: paper
pixel_sigma: 2.0
blur_sigma_px: 0.5
salt_pepper: 0.0002
pose_xy_mm: 0.05
pose_z_mm: 0.05
pose_yaw_deg: 0.01
calib_center_px: 0.05
calib_xi: 0.002
draw: rows          # image noise from streams addressed by pixel (rows) or numpy's whole-image draw (image, before issue 17)
