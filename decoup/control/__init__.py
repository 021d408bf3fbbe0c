"""Whole-body control: the mobile Panda tracks the floating gripper through a QP over its 11 joints (placo)."""
