# The simulated rig rendered by MuJoCo (softgrasp/hardware/mujoco/rig.py): the world execute=mujoco grasps in,
# with a room, lights and shadows, the hand and the arm in view; a cube map resampled through the camera model.
# Slower than capture=sim (~1 s a view with its background on 2 cores: python -m softgrasp bench).
_target_: softgrasp.hardware.mujoco.rig.MujocoRig
name: mujoco
path:
  radius_mm: 200.0
  center_mm: [0.0, 0.0]
  arc_deg: 360.0
  start_deg: -90.0
  yaw_mode: face_center
  fixed_yaw_deg: 0.0
grasp_plane_z_mm: 69.0
supersample: true
backgrounds: true     # the empty scene at each pose comes for free (the object's geoms hidden)
background_frames: 1  # frames of the empty scene at each pose (each its own noise), combined by their median
view_frames: 1        # frames taken at each view (each its own noise), combined by their median
retries: 2
world:
  wall: plain           # plain | stripes | checker
  wall_bgr: [150, 165, 175]
  shadows: true
  clutter: 0            # boxes and cylinders on the table, outside the camera circle
  hand_in_view: true
  face_px: 384          # texels across each cube face
  band_deg: 12.0        # the band about the horizon (the scan circle) rendered finely ...
  band_px_per_deg: 20.0 # ... at this many texels a degree (a pixel of the scan circle is 0.82°)
  rays_per_px: 16
  offsamples: 8
