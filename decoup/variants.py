"""The variants of the paper's Table I, named once: how a skill reaches the drawer (the floating gripper itself,
or the robot tracking it) and what it sees (the true object state, or the vision estimate); and the baselines
that control the robot directly."""

VARIANTS = ("ee-s", "robot-s", "ee-v", "robot-v", "sac-robot", "bc-robot", "bcq-robot")
TRACKED = ("robot-s", "robot-v")  # the robot follows the floating gripper through the whole-body controller
VISION_VARIANTS = ("ee-v", "robot-v")  # the object state from the PointNet ensembles
TRUE_STATE_SKILL = ("ee-s", "robot-s")  # the decoupled skill on the true object state
IL_VARIANTS = ("bc-robot", "bcq-robot")  # decoup train-il's baselines
