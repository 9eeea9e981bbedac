# The simulated rig: the renderer (16 staggered rays in the pixels that matter) on an arm with pose error.
_target_: softgrasp.hardware.sim.rig.SimRig
name: sim
path:
  radius_mm: 200.0
  center_mm: [0.0, 0.0]
  arc_deg: 360.0
  start_deg: -90.0
  yaw_mode: face_center
  fixed_yaw_deg: 0.0
grasp_plane_z_mm: 69.0
supersample: true
backgrounds: false    # also render the empty scene at each pose (for segment=background)
background_frames: 1  # frames of the empty scene at each pose, combined by their median (docs/hardware.md)
view_frames: 1        # frames taken at each view, each its own noise, combined by their median
render_threads: 0     # render the planned whole views ahead on this many threads (0: the cores, up to 4)
retries: 2
world:
  wall: plain         # plain (a smoothly painted wall) | stripes (hard colour edges every 15°)
