# @package _global_
# The embedded default main job and the project's recipe (not the paper's: see preset=paper): oracle
# demonstrations, relative features and LayerNorm critics let SAC learn within a CPU budget.
preset_name: quick
robot:
  camera: {width: 64, height: 64}
preview: {cols: 5, size: 192, shader: default}
oracle: {episodes_per_cabinet: 4}
rl:
  total_steps: 60000      # the skill's training budget (learning curve in BENCHMARKS.md)
  warmup_steps: 5000
  utd: 0.5
  eval_every: 10000
  eval_episodes: 10
  checkpoint_every: 5000
  demo_episodes: 100      # beyond the paper: oracle demonstrations in half of every batch
  critic_layer_norm: true
eval:
  episodes: 10
  seeds: [0]
  workers: 2
collect:
  episodes: 60            # the vision targets need the variety of many episodes
  episodes_per_shard: 5
  workers: 2
vision:
  members: 3
  epochs: 15
il:
  steps: 2000
  batch_size: 64
  checkpoint_every: 500
