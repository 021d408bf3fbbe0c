# The paper's 13-DoF robot: base x, y, yaw, lift; 7 Panda arm joints; 2 fingers.
name: mobile_panda
arm_vel_limit: 3.141592653589793   # rad/s
base_vel_limit: [1.0, 1.0, 1.5, 0.5]   # x, y (m/s), yaw (rad/s), lift (m/s)
# The floating world the robot follows: virtual-joint drive damping, force limit; [] = the skill's training drive
reference_drive: []
# The hand pose the robot tracks: commanded (where the skill's step drives the floating hand) | reached
track: commanded
camera:          # three body-mounted RGB-D cameras, as in ManiSkill1
  width: 64
  height: 64
  fov_deg: 60.0
  shader: minimal
