# Replay a recorded dataset (docs/formats.md): capture=replay capture.dataset=<folder, or a name under datasets/>.
# The camera model, the grasp plane's height and the truth come from the dataset; a smaller n
# takes an evenly spaced subset (result.json views[i].dataset_view says which), a larger n
# replays every view and says so. See docs/hardware.md.
_target_: softgrasp.hardware.replay.ReplayRig
name: replay
dataset: null          # required: e.g. rect_prism_paper, or a path
grasp_plane_z_mm: 69.0 # not used: the dataset's own grasp_plane_z_mm is (the shipped datasets: 69 mm)
retries: 0             # a recorded image does not get better on a second read
extra:
  camera: dataset      # dataset: the model the recording used; config: the run's camera= (a new calibration)
  truth_height_mm: null  # when the dataset has no truth.height_mm (default: 2 x grasp plane height)
