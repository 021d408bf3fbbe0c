# Fetch, ManiSkill's shipped model (ManiSkill 3's own OpenCabinetDrawer robot): base x, y, yaw (virtual joints) and
# torso lift, a 7-DoF arm, two prismatic fingers of its own, a head held still. A real Fetch drives on two wheels,
# so its base moves along its heading (robot.base=diff_drive; holonomic stays available). Velocity limits are its
# URDF's: torso 0.1 m/s, arm joints 1.26-2.27 rad/s (the slowest for all seven).
name: fetch
base: diff_drive
base_vel_limit: [1.0, 1.0, 1.5, 0.1]
arm_vel_limit: 1.256
# The body cameras 0.3 m further forward than on the mobile Panda, ahead of Fetch's head. `decoup robots check
# robot=fetch` from the start pose: 24 robot and 513 drawer points of 1,200; with the mobile Panda's placement
# (robot.camera.position=[-0.1,0.0,1.5]) Fetch's head and torso fill 1,110 and leave the drawer 58.
camera: {position: [0.2, 0.0, 1.5]}
model:
  urdf: robots/fetch/fetch.urdf
  base_joints: [root_x_axis_joint, root_y_axis_joint, root_z_rotation_joint, torso_lift_joint]
  arm_joints: [shoulder_pan_joint, shoulder_lift_joint, upperarm_roll_joint, elbow_flex_joint, forearm_roll_joint,
               wrist_flex_joint, wrist_roll_joint]
  finger_joints: [l_gripper_finger_joint, r_gripper_finger_joint]
  finger_links: [l_gripper_finger_link, r_gripper_finger_link]
  # the fingers' inner faces (1.57 cm from each link's origin towards the other finger), along the approach
  finger_pads: [[-0.025, 0.0157, 0.0, 0.025, 0.0157, 0.0], [-0.025, -0.0157, 0.0, 0.025, -0.0157, 0.0]]
  finger_range: [0.0, 0.04]  # metres from closed, as the skill's: 0.04 each is 8 cm between the fingers
  held_joints: {head_pan_joint: 0.0, head_tilt_joint: 0.0}
  hand_link: gripper_link
  # The skill's hand frame (approach z, fingers along y) on gripper_link (approach x, fingers along y): a quarter
  # turn about y, placed so that Fetch's fingertips (3.1 cm ahead of its pads' centre) are where the Panda's are
  # (0.9 cm ahead of its TCP). With the pads' centre on the Panda's TCP instead (x = -0.1034) the longer fingers
  # hit the drawer front before they reach a ledge (on val: BENCHMARKS.md, "One skill, many robots").
  hand_offset: [-0.0824, 0.0, 0.0, 0.7071068, 0.0, 0.7071068, 0.0]
  camera_mount: base_link
  # IK on this URDF (decoup robots check robot=fetch): the hand at the floating gripper's start
  rest: {torso_lift_joint: 0.2804, shoulder_pan_joint: -1.1256, shoulder_lift_joint: 0.2015,
         upperarm_roll_joint: 0.2903, elbow_flex_joint: 1.6479, forearm_roll_joint: 2.025, wrist_flex_joint: 1.4276,
         wrist_roll_joint: -1.9468}
