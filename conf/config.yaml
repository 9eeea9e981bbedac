# softgrasp primary config. Every key is typed by softgrasp/config.py (a typo is refused).
defaults:
  - base_config
  - object: rect_prism
  - camera: paper_omni
  - capture: sim
  - noise: none
  - pipeline: camera      # the stages and their order (conf/pipeline/)
  - segment: redness      # one option per stage group; each is a class and a YAML file
  - scan: coverage
  - cones: silhouette
  - hull: polygon
  - edges: pivot
  - grasp: paper
  - execute: mujoco
  - metrics: truth
  - oracle: exact
  - _self_

k1: 1.0      # weight of the contact distance d (normalised by the hull's enclosing radius)
k2: 0.01     # weight of the contact angle α [deg]; the triangle's switch to a vertex grasp is at ≈0.006
n: 36        # number of views on the camera circle
seed: 0      # every random choice (noise, poses) derives from it

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: outputs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  callbacks:
    summary:  # at the end of a multirun: summary.parquet / summary.csv in the sweep folder
      _target_: softgrasp.sweeps.callback.SummaryCallback
