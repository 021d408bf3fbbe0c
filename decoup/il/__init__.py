"""Imitation / offline-RL baselines that control the mobile Panda directly from point clouds (BC-robot, BCQ-robot)."""
