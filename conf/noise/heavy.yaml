# A poor rig: noisy camera, soft focus, a cheap arm (±0.5 mm) and a rough calibration.
name: heavy
pixel_sigma: 8.0
blur_sigma_px: 1.0
salt_pepper: 0.002
pose_xy_mm: 0.25
pose_z_mm: 0.25
pose_yaw_deg: 0.1
calib_center_px: 0.3
calib_xi: 0.01
draw: rows          # image noise from streams addressed by pixel (rows) or numpy's whole-image draw (image, before issue 17)
