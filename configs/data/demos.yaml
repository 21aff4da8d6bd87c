# Scripted-expert demonstrations in robomimic's HDF5 layout; collected on first use.
_target_: vla.data.datamodule.DemoDataModule
dataset_path: ${paths.data_dir}/demos/${env.task}.hdf5
obs_keys: ${model.policy.state_keys}
horizon: ${model.policy.horizon}
num_demos: 100
val_fraction: 0.1
batch_size: 256
num_workers: 0
seed: ${seed}
feature_cache_dir: ${paths.data_dir}/feature_cache   # frozen-encoder features; null = encode on the fly
tasks: null              # several tasks: [Lift, Stack, ...] with dataset_path containing {task}
augment: null            # e.g. {crop_scale: 0.95} (GR00T-style; needs feature_cache_dir=null)
collect:
  env: ${env}
  workers: 2
  seed: 0
  noise:
    action_std: 0.05
    speed_range: [0.5, 1.0]
    pause_range: [0, 6]
    waypoint_jitter: 0.01
    path_std: 0.0          # human-like wobble: a smooth (OU) offset of the path in metres, fading near contact
    path_tau: 15.0         # its correlation time in control steps
    contact_distance: 0.05 # metres from a target where the wobble has faded out
