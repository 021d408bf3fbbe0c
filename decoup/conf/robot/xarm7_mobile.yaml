# A UFactory xArm7 on the mobile Panda's base, with the Panda hand on its flange: the skill's own gripper on another
# arm and kinematics. The URDF is generated from the shipped files (decoup/sim/robots.py, grafted_urdf_text): the
# mobile Panda without its arm, the xArm7 where the Panda's first joint was (shoulder at the same place and
# direction), the Panda hand with its fingers on the xArm's last link.
name: xarm7_mobile
model:
  urdf: robots/panda/mobile_panda_single_arm.urdf
  graft: {arm: robots/xarm7/xarm7.urdf, arm_root: link_base, replace: right_panda_link1, mount: body_link,
          mount_xyz: "0.08083 -0.0342 0.2885", mount_rpy: "1.57079 0 0", hand: right_panda_hand, flange: link7,
          hand_xyz: "0 0 0", hand_rpy: "0 0 0"}
  base_joints: [root_x_axis_joint, root_y_axis_joint, root_z_rotation_joint, linear_actuator_height]
  arm_joints: [joint1, joint2, joint3, joint4, joint5, joint6, joint7]
  finger_joints: [right_panda_finger_joint1, right_panda_finger_joint2]
  finger_links: [right_panda_leftfinger, right_panda_rightfinger]
  finger_pads: [[0.0, 0.0, 0.036, 0.0, 0.0, 0.054], [0.0, 0.0, 0.036, 0.0, 0.0, 0.054]]
  finger_range: [0.0, 0.04]
  hand_link: right_panda_hand
  camera_mount: mobile_base
  # IK on the grafted URDF (decoup robots check robot=xarm7_mobile): the hand at the floating gripper's start
  rest: {linear_actuator_height: 0.7704, joint1: 1.4338, joint2: -1.1589, joint3: -1.8486, joint4: 1.5864,
         joint5: 1.1638, joint6: 0.3608, joint7: 0.8039}
