# @package _global_
# The embedded default main job: minutes on 2 CPU cores, results that mean something.
preset_name: quick
robot:
  camera: {width: 64, height: 64}
preview: {cols: 5, size: 192, shader: default}
oracle: {episodes_per_cabinet: 4}
rl:
  total_steps: 60000      # run C's budget: 1.00 on train and test cabinets (BENCHMARKS.md)
  warmup_steps: 5000
  utd: 0.5
  eval_every: 10000
  eval_episodes: 10
  checkpoint_every: 5000
  demo_episodes: 100      # beyond the paper: oracle demonstrations in half of every batch (BENCHMARKS.md, run C)
  critic_layer_norm: true
eval:
  episodes: 10
  seeds: [0]
  workers: 2
collect:
  episodes: 60            # 20 gave a 6.9 cm handle error; the vision targets need the variety (BENCHMARKS.md)
  episodes_per_shard: 5
  workers: 2
vision:
  members: 3
  epochs: 15
il:
  steps: 2000
  batch_size: 64          # BC-robot's documented run (BENCHMARKS.md, "Baselines from demonstrations", session 9)
  checkpoint_every: 500
