# @package _global_
# Seconds: for tests. Results mean nothing.
preset_name: smoke
robot:
  camera: {width: 32, height: 32}
preview: {cols: 3, size: 64, shader: minimal}
oracle: {episodes_per_cabinet: 1}
rl:
  total_steps: 300
  warmup_steps: 100
  frames_per_batch: 50
  utd: 0.5
  batch_size: 32
  hidden: [32, 32]
  workers: 2
  eval_every: 150
  eval_episodes: 1
  checkpoint_every: 100
  demo_episodes: 0
  critic_layer_norm: false
eval:
  episodes: 1
  seeds: [0]
  workers: 1
collect:
  workers: 1
  episodes: 2
  episodes_per_shard: 1
  max_steps: 6
vision:
  members: 2
  epochs: 2
  batch_size: 4
  width: [16, 32]
il:
  steps: 6
  batch_size: 4
  hidden: [16, 16]
  width: [16, 32]
  feature_dim: 16
  samples: 2
  act_samples: 4
  checkpoint_every: 3
pipeline:
  heldout_episodes: 1
