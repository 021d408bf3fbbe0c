# @package _global_
# Table II: the paper's three random splits (cabinets.split_id=1..3, each 15 training and 10 test cabinets; val is
# the same in all), the skill with and without vision, three trainings per split.
experiment_name: table_ii
pipeline:
  variants: [ee-s, ee-v]
  columns: [train, test]
  trainings: [0, 1, 2]
  grid: {cabinets.split_id: [1, 2, 3]}
  sets:
    train: {episodes: 15, seeds: [0, 1]}
    test: {episodes: 10, seeds: [0, 1, 2]}
