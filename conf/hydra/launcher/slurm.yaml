# A SLURM cluster, from a login node:
#   python -m softgrasp run --multirun hydra/launcher=slurm hydra.launcher.partition=<partition> ...
# submits one array job (one task a run), waits for it, then writes summary.parquet /
# summary.csv like a local sweep. A run is single-threaded and short (n=36: ~2-5 s), so
# 1 CPU and 2 GB a task. Edit `partition` (and `account` / `qos` if your site needs them)
# here or on the command line; `setup` lines run in the batch script before each task
# (load modules, activate the environment that has softgrasp installed).
# Extends the plugin's `submitit_slurm` (its schema checks every key); named `slurm` because
# a file named like the plugin's config would shadow it (see cores.yaml).
defaults:
  - submitit_slurm

partition: cpu            # EDIT: your site's CPU partition (`sinfo -s` lists them)
account: null             # EDIT if your site bills jobs to an account
qos: null
timeout_min: 20           # per run
cpus_per_task: 1
mem_gb: 2
tasks_per_node: 1
nodes: 1
name: softgrasp           # the job name in squeue
array_parallelism: 64     # at most this many runs at once
max_num_timeout: 0        # a run does not checkpoint: never resubmit on timeout
submitit_folder: ${hydra.sweep.dir}/.submitit/%j   # submitit's pickles and the tasks' logs
additional_parameters: {} # any other sbatch option, e.g. {mail-type: END, mail-user: me@lab.org}
setup:
  - export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
