# Every local core: `python -m softgrasp run --multirun hydra/launcher=cores ...`
# Hydra's joblib launcher (loky worker processes, reused from job to job), with softgrasp's
# settings. Named `cores`, not `joblib`: a file named like the plugin's own config would
# shadow it, and then `defaults: [joblib]` names the file itself (endless recursion,
# hydra#1828) and without it Hydra 1.3 matches the schema by name with a deprecation
# warning in every worker. `hydra/launcher=joblib` (the plugin's defaults) works as well.
defaults:
  - joblib

n_jobs: -1        # one worker per core; hydra.launcher.n_jobs=2 to pin
verbose: 0        # > 0: joblib prints its progress
batch_size: 1     # hand out one run at a time: runs take seconds, a slow one must not hold back others
