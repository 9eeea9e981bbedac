format: softgrasp-dataset/1
camera:
  model: mei
  image_size: [640, 480]
  K:
  - [66.5, 0.0, 319.50514838400073]
  - [0.0, 66.5, 239.45097364144848]
  - [0.0, 0.0, 1.0]
  D: [0.0, 0.0, 0.0, 0.0]
  xi: 0.9483650433501554
  tilt_rpy_deg: [0.0, 0.0, 0.0]
  max_elevation_deg: 45.0
  min_depression_deg: 80.0
grasp_plane_z_mm: 69.0
truth:
  cross_section_mm:
  - [-14.212076196836527, -33.573480581601764]
  - [49.860342452686844, -13.984576365178404]
  - [40.21207619683653, 17.573480581601764]
  - [-23.860342452686844, -2.0154236348215964]
  object: rect_prism
  corners: [true, true, true, true]
  height_mm: 138.0
provenance:
  command: python -m softgrasp record capture=sim object=rect_prism noise=paper n=8 object.pose.x_mm=13
    object.pose.y_mm=-8 object.pose.yaw_deg=17 out=datasets/rect_prism_paper
  backend: softgrasp.hardware.sim.rig.SimRig
  softgrasp_version: 0.1.0
  recorded_utc: '2026-12-13T14:09:24Z'
  n_planned: 8
  seed: 0
  noise: paper
  skipped: []
