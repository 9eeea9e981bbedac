# The local stand-in for the cluster: `python -m softgrasp run --multirun hydra/launcher=slurm_local ...`
# runs each run as its own process through submitit's LocalExecutor (the code path of
# `slurm`, pickles and logs under .submitit/, without a scheduler); tested in
# tests/test_sweeps.py. Extends the plugin's `submitit_local` (see cores.yaml for the name).
defaults:
  - submitit_local

timeout_min: 20
cpus_per_task: 1
mem_gb: 2
tasks_per_node: 1
nodes: 1
name: softgrasp
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
