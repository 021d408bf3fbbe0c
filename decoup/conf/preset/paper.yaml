# @package _global_
# The paper's recipe: pure SAC (no demonstrations, no relative features, no LayerNorm critics) for the skill and
# for SAC-robot, at its budgets (3M env steps, 3 seeds x 100 episodes). Hours to days on CPU; use sim=gpu on a GPU.
preset_name: paper
robot:
  camera: {width: 128, height: 128}
preview: {cols: 5, size: 256, shader: default}
oracle: {episodes_per_cabinet: 12}
rl:
  total_steps: 3000000
  warmup_steps: 10000
  utd: 1.0
  eval_every: 100000
  eval_episodes: 30
  checkpoint_every: 50000
  demo_episodes: 0
  relative_features: false
  critic_layer_norm: false
controller:
  lookahead_every: 1   # the paper's look-ahead, every step
eval:
  episodes: 100
  seeds: [0, 1, 2]
  workers: 1
collect:
  workers: 1
  episodes: 1000
  episodes_per_shard: 20
vision:
  members: 5
  epochs: 100
il:
  encoder: pointnet_transformer   # the paper's baselines: PointNet + Transformer
  steps: 50000
  batch_size: 128
  checkpoint_every: 5000
