# @package _global_
# Seconds: for tests. Results mean nothing.
preset_name: smoke
robot:
  camera: {width: 32, height: 32}
preview: {cols: 3, size: 64, shader: minimal}
oracle: {episodes_per_cabinet: 1}
