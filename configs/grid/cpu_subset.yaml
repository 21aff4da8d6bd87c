# @package _global_
# The low-dim + language subset that fits ~2 h on 2 CPU cores (measured: ~55 env steps/s per evaluation
# process with 4 batched envs, two processes at once; failed episodes run to the horizon cap). The policy is
# trained on all five tasks with 2 training seeds. Measured after 15 epochs on the first two blocks: Lift
# succeeds 20-45% of the time and Door 3-30%; Stack and PickPlaceCan almost never (<= 9%), so they keep
# those 2 blocks (34 pairs, training seed 0) to show where they saturate. Lift gets 2 training seeds x 3
# noise seeds x 17 initial states = 102 pairs per cell in each of the three conditions, Door 102 nominal
# pairs (it has no free object to displace), and the AAC ablations (N, alpha) one block of Lift displaced
# (training seed 0, noise seed 0). NutAssemblyRound is trained on but not evaluated.
grid_name: cpu_subset
parts:
  main:                   # four tasks, blocks (seed 0, noise 0) and (seed 0, noise 1)
    strategies: [fixed_sweep, ensemble, ema, bid, aac]
    tasks: [Lift, Stack, PickPlaceCan, Door]
    conditions: [nominal]
    train_seeds: [0]
    noise_seeds: [0, 1]
    episodes: 17
  lift_seed0:             # Lift's third nominal block of training seed 0, and its perturbed conditions
    strategies: [fixed_sweep, ensemble, ema, bid, aac]
    tasks: [Lift]
    conditions: [nominal]
    train_seeds: [0]
    noise_seeds: [2]
    episodes: 17
  lift_perturbed_seed0:
    strategies: [fixed_sweep, ensemble, ema, bid, aac]
    tasks: [Lift]
    conditions: [ood_init, displaced]
    train_seeds: [0]
    noise_seeds: [0, 1, 2]
    episodes: 17
  ablation:               # one block (17 pairs per variant): what the 2-hour budget left for it
    strategies: [aac_ablation]
    tasks: [Lift]
    conditions: [displaced]
    train_seeds: [0]
    noise_seeds: [0]
    episodes: 17
  lift_seed1:             # training seed 1: Lift in every condition
    strategies: [fixed_sweep, ensemble, ema, bid, aac]
    tasks: [Lift]
    conditions: [nominal, ood_init, displaced]
    train_seeds: [1]
    noise_seeds: [0, 1, 2]
    episodes: 17
  door_seed0:             # Door's remaining nominal blocks (with main's two: 6 blocks = 102 pairs)
    strategies: [fixed_sweep, ensemble, ema, bid, aac]
    tasks: [Door]
    conditions: [nominal]
    train_seeds: [0]
    noise_seeds: [2]
    episodes: 17
  door_seed1:
    strategies: [fixed_sweep, ensemble, ema, bid, aac]
    tasks: [Door]
    conditions: [nominal]
    train_seeds: [1]
    noise_seeds: [0, 1, 2]
    episodes: 17
