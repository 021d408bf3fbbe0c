# `decoup sweep`: hydra multirun over pipeline jobs, e.g. the Fig. 5 and Table II sweeps
#   decoup sweep cabinets.train_size=5,10,15 seed=0,1,2
#   decoup sweep cabinets.split_id=1,2,3 seed=0,1,2 'pipeline.variants=[ee-s,ee-v]'
# Each job runs the pipeline for its configuration (artifacts in the shared outputs_dir, finished steps skipped);
# the report that gathers them is written once, after the last job.
# Launcher: local processes (hydra-joblib-launcher) by default; on a SLURM cluster pass
#   hydra/launcher=submitit_slurm hydra.launcher.partition=<name> hydra.launcher.timeout_min=600
# (pip install 'decoup[slurm]').
defaults:
  - config
  - override hydra/launcher: joblib
  - _self_

pipeline:
  variants: [ee-s]
  report: false

hydra:
  sweep:
    dir: ${outputs_dir}/sweeps/${now:%Y%m%d-%H%M%S}
    subdir: job-${hydra.job.num}
  launcher:
    n_jobs: 2   # jobs at once on this machine
