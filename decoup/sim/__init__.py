"""The simulated world: procedural cabinets, the drawer task, agents, cameras and point clouds (ManiSkill 3)."""
