# @package _global_
# The paper's budgets (3M env steps, 3 seeds x 100 episodes). Hours to days on CPU; use sim=gpu on a GPU.
preset_name: paper
robot:
  camera: {width: 128, height: 128}
preview: {cols: 5, size: 256, shader: default}
oracle: {episodes_per_cabinet: 12}
