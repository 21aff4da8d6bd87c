# BID's weak policy: the checkpoint after a few epochs of this run.
weak_checkpoint:
  _target_: vla.callbacks.WeakCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  epoch: 3
  filename: weak.ckpt
