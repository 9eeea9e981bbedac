name: none
pixel_sigma: 0.0
blur_sigma_px: 0.0
salt_pepper: 0.0
pose_xy_mm: 0.0
pose_z_mm: 0.0
pose_yaw_deg: 0.0
calib_center_px: 0.0
calib_xi: 0.0
draw: rows          # image noise from streams addressed by pixel (rows) or numpy's whole-image draw (image, before issue 17)
