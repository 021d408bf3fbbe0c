# @package _global_
# README's Table I: eight variants x four cabinet sets x three trainings of the skill and of each SAC-robot (pure, as
# the paper ran it, and with the recipe's demonstrations; one of BC and of BCQ), 30 episodes per training and column.
#   decoup pipeline experiment=table_i        (resumable: run it again after a kill)
#   decoup report experiment=table_i
experiment_name: table_i
pipeline:
  variants: [ee-s, robot-s, ee-v, robot-v, sac-robot, sac-robot+demos, bc-robot, bcq-robot]
  columns: [train, test, ood, libero]
  trainings: [0, 1, 2]
  il_trainings: [0]
  sets:
    train: {episodes: 15, seeds: [0, 1]}
    test: {episodes: 10, seeds: [0, 1, 2]}
    ood: {episodes: 10, seeds: [0, 1, 2]}
    libero: {episodes: 10, seeds: [0, 1, 2]}
