"""What an evaluation records of one `DecoupDrawer-v1` episode, from its step outputs (env 0 of a batch).

Beside success, length, return and the final opening: how near the fingers came to the handle and whether they
ever closed around it, which says where a failed episode failed (never reached the handle, reached it but did not
grasp, grasped but did not pull).
"""

from __future__ import annotations


class EpisodeTally:
    def __init__(self):
        self.success, self.grasped, self.length, self.ret = False, False, 0, 0.0
        self.reach, self.opening = float("inf"), 0.0

    def add(self, reward, info: dict) -> None:
        self.length += 1
        self.ret += float(reward[0])
        self.success |= bool(info["success"][0])
        self.grasped |= bool(info["ee_close_to_handle"][0])
        self.reach = min(self.reach, float(info["dist_ee_to_handle"][0].max()))  # the farther finger's distance
        self.opening = float(info["opening_frac"][0])

    def record(self) -> dict:
        """success, length, ret, opening (final fraction of the travel), reach_cm (the fingers' closest approach to
        the handle's grasp box: the farther finger's distance, 0 when both touch it), grasped (ever around it)."""
        return dict(success=self.success, length=self.length, ret=self.ret, opening=self.opening,
                    reach_cm=self.reach * 100, grasped=self.grasped)
