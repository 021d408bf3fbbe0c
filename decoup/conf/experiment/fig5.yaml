# @package _global_
# Fig. 5: success on the test cabinets against the number of training cabinets (the first 5, 10 or 15 of the train
# split), the skill on the floating gripper and on the robot, three trainings per size.
experiment_name: fig5
pipeline:
  variants: [ee-s, robot-s]
  columns: [test]
  trainings: [0, 1, 2]
  grid: {cabinets.train_size: [5, 10, 15]}
  sets:
    test: {episodes: 10, seeds: [0, 1, 2]}
