# The paper's 13-DoF robot: ManiSkill's mobile Panda (base x, y, yaw, lift; 7 Panda arm joints; 2 fingers).
# A robot is this file plus its URDF (decoup/sim/robots.py reads it; `decoup robots check robot=<name>` checks it).
# The robot section's other settings (velocity limits, base kind, cameras) and their defaults are in
# decoup/config.py; a robot file may set them too.
name: mobile_panda
model:
  urdf: robots/panda/mobile_panda_single_arm.urdf
  base_joints: [root_x_axis_joint, root_y_axis_joint, root_z_rotation_joint, linear_actuator_height]
  arm_joints: [right_panda_joint1, right_panda_joint2, right_panda_joint3, right_panda_joint4, right_panda_joint5,
               right_panda_joint6, right_panda_joint7]
  finger_joints: [right_panda_finger_joint1, right_panda_finger_joint2]
  finger_links: [right_panda_leftfinger, right_panda_rightfinger]
  # ManiSkill1's pad sample line: along each finger's z, 3.6-5.4 cm from its origin
  finger_pads: [[0.0, 0.0, 0.036, 0.0, 0.0, 0.054], [0.0, 0.0, 0.036, 0.0, 0.0, 0.054]]
  finger_range: [0.0, 0.04]  # the floating gripper's own hand: the same fingers
  hand_link: right_panda_hand  # the skill's hand frame itself (hand_offset: identity)
  camera_mount: mobile_base
  # IK on this URDF: the hand forward (base +x), fingers opening vertically, at the floating gripper's start
  rest: {linear_actuator_height: 0.654, right_panda_joint1: 1.051, right_panda_joint2: -1.033,
         right_panda_joint3: -1.59, right_panda_joint4: -2.129, right_panda_joint5: 1.91, right_panda_joint6: 2.851,
         right_panda_joint7: 0.901}
