"""Joint names of the mobile Panda (no heavy imports: the config validation uses them)."""

BASE_JOINTS = ["root_x_axis_joint", "root_y_axis_joint", "root_z_rotation_joint", "linear_actuator_height"]
ARM_JOINTS = [f"right_panda_joint{i}" for i in range(1, 8)]
FINGER_JOINTS = ["right_panda_finger_joint1", "right_panda_finger_joint2"]
N_BASE_ARM = len(BASE_JOINTS) + len(ARM_JOINTS)  # the joints the whole-body controller moves
