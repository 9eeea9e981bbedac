# A real camera through cv2.VideoCapture (a device index, a video file or a stream URL), with the
# pose of each view from an arm driver or from a turntable's angle. See docs/hardware.md.
#   capture=opencv capture.extra.source=0 capture.extra.arm._target_=mylab.arm.MyArm camera.file=camera.yaml
#   capture=opencv capture.extra.source=turn.avi capture.extra.poses=turntable camera.file=camera.yaml
_target_: softgrasp.hardware.opencv_camera.OpenCVRig
name: opencv
path:                  # the arm's circle; for a turntable, start_deg places the fixed camera
  radius_mm: 200.0
  center_mm: [0.0, 0.0]
  arc_deg: 360.0
  start_deg: -90.0
  yaw_mode: face_center
  fixed_yaw_deg: 0.0
grasp_plane_z_mm: 69.0
supersample: false
retries: 2             # a timed-out or bad frame is read again this many times, then the view is skipped
timeout_ms: 1000       # per read
view_frames: 1         # a live camera: frames taken at each view, combined by their per-pixel median
background_frames: 1   # background=pass: frames of the empty scene at each pose, likewise
extra:
  source: null         # required: 0 (device index), path/to/video.avi, frames/%03d.png, rtsp://host/stream
  api: any             # cv2 backend: any, ffmpeg, gstreamer, v4l2, dshow, msmf, avfoundation, images
  flush_frames: 2      # live sources: buffered frames dropped before each read (older than the move)
  frame_start: 0       # video files: frame of view 0 ...
  frame_step: 1        # ... and the frames between views
  poses: arm           # arm | turntable
  background: null     # the empty scene for segment=background: null | empty.png (a fixed camera) | empty.avi or empty/%03d.png (the same poses) | pass (the arm walks the poses first; docs/hardware.md)
  arm:                 # poses=arm: the arm's driver, a softgrasp.hardware.base.Arm subclass, and its arguments
    _target_: null     #   capture.extra.arm._target_=mylab.devices.LabArm +capture.extra.arm.host=10.0.0.2
  hand:                # optional: a softgrasp.hardware.base.Hand subclass; opened on connect and on every exit
    _target_: null
  turntable:           # poses=turntable: the object turns, the camera stays
    center_mm: null    # the turntable axis, world mm (null: path.center_mm)
    camera: null       # the fixed camera {x_mm, y_mm, z_mm, yaw_deg} (null: on path at start_deg, facing the axis)
    direction: ccw     # the turntable's sense of rotation seen from above
    start_deg: 0.0     # angle of view 0 ...
    step_deg: null     # ... and between views (null: 360/n, one full turn)
    angles_deg: null   # or the angle of each frame, a list (a longer list gives an evenly spaced subset)
    frames: null       # with angles_deg: the video frame of each angle (null: 0, 1, 2, ...)
    angles_file: null  # or a CSV log with columns frame,angle_deg
