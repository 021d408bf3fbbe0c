"""Reinforcement learning with TorchRL: the env adapter, SAC wiring, policy loading."""
