# The paper's 13-DoF robot: base x, y, yaw, lift; 7 Panda arm joints; 2 fingers. Its settings and their defaults
# are the robot section of decoup/config.py (`decoup config show` lists them).
name: mobile_panda
