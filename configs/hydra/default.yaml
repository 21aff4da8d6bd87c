run:
  dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}
sweep:
  dir: ${paths.log_dir}/${task_name}/multiruns/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra.job.num}
job_logging:
  root:
    level: INFO
callbacks:
  run_directory:  # remembers the run's output directory, which the entry point's last log line names
    _target_: vla.utils.hydra_run.RunDirectory
