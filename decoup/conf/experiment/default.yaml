# @package _global_
# The main job, `decoup pipeline` with no argument: one training of the skill and of SAC-robot; ee-s, robot-s,
# ee-v, robot-v and SAC-robot on the skill's train cabinets, the test split, the ood family and LIBERO's cabinets
# (where the [libero] extra is installed). Its values are the defaults of decoup/config.py (pipeline section).
experiment_name: default
