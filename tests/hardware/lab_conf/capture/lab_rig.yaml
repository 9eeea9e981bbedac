# A lab's own capture config, kept in the lab's own folder (not in softgrasp's conf/) and
# found with hydra.searchpath=[file:///path/to/lab_conf]; chosen with capture=lab_rig.
_target_: tests.hardware.fake_lab_driver.LabRig
name: lab_rig
grasp_plane_z_mm: 69.0
retries: 1
extra:
  frames: ???           # the frame grabber's folder (required)
  arm_args: {host: 10.0.0.2, resolution_mm: 0.01}
