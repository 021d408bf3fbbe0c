# @package _global_
# One skill, many robots: the skills of three trainings, unchanged, executed through the whole-body QP by every
# robot that ships (with the state, and with each robot's own vision ensembles), beside ee-s, on the test cabinets.
experiment_name: robots
pipeline:
  variants: [ee-s, robot-s, robot-v]
  columns: [test]
  trainings: [0, 1, 2]
  robots: [mobile_panda, fetch, xarm7_mobile]
  sets:
    test: {episodes: 10, seeds: [0, 1, 2]}
