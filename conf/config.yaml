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
  - checks: views
  - edges: pivot
  - grasp: paper
  - execute: mujoco
  - metrics: truth
  - oracle: exact
  - recording: full       # full (run.rrd with images, plots) | off (result.json only: the sweep mode)
  - _self_
  - override hydra/job_logging: softgrasp  # warnings on stderr, run.log only when something is logged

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
  help:
    app_name: softgrasp
    header: |-
      python -m softgrasp run [overrides]: one run of the pipeline (capture, segment, scan, cones, hull,
      edges, grasp, execute, metrics), writing result.json, run.rrd and plots/ into its run folder.

      Examples:
        python -m softgrasp run object=tri_prism n=36 k2=0.01 noise=paper
        python -m softgrasp run pipeline=oracle object=tri_prism k2=0.001 execute=dryrun
        python -m softgrasp run object=tri_prism capture.policy=nbv   (choose each next view)
        python -m softgrasp run --multirun k2=0.001,0.01 hydra/launcher=cores
        python -m softgrasp run --multirun 'object.pose.yaw_deg=range(0,90,3)' recording=off execute=dryrun \
            hydra/launcher=cores                 (the sweep mode: result.json only, on the scan band alone)
        python -m softgrasp run --cfg job        (print the composed config)
    footer: |-
      A stage is replaced by its _target_ (segment._target_=mylab.MySegment) or inserted in
      pipeline.stages: docs/extending.md. Old names (perception=oracle, ...) still work, with a note.
    template: |-
      ${hydra.help.header}

      Config groups (group=option):
      ${softgrasp_groups:}

      The composed config (override any key: key=value; add one: +key=value):

      $CONFIG
      ${hydra.help.footer}
  callbacks:
    summary:  # at the end of a multirun: summary.parquet / summary.csv in the sweep folder
      _target_: softgrasp.sweeps.callback.SummaryCallback
