"""What an evaluation records of one `DecoupDrawer-v1` episode, from its step outputs (env 0 of a batch).

Beside success, length, return and the final opening: how near the fingers came to the handle and whether they
ever closed around it, which says where a failed episode failed (never reached the handle, reached it but did not
grasp, grasped but did not pull); and how much of the opening happened while the fingers were not around the
handle, which tells a drawer pulled by its grasp from one dragged by a hand hooked on the handle (a success
without `grasped`, or one that lost its grasp half way).
"""

from __future__ import annotations

# A drawer that made at least this share of its travel while the fingers were outside the grasp box was opened by
# something other than the grasp: more than half of the 0.9 a success needs.
HOOKED_SHARE = 0.5


class EpisodeTally:
    def __init__(self):
        self.success, self.grasped, self.length, self.ret = False, False, 0, 0.0
        self.reach, self.opening = float("inf"), 0.0  # every drawer starts closed
        self.opened_ungrasped = 0.0

    def add(self, reward, info: dict) -> None:
        self.length += 1
        self.ret += float(reward[0])
        self.success |= bool(info["success"][0])
        close = bool(info["ee_close_to_handle"][0])
        self.grasped |= close
        self.reach = min(self.reach, float(info["dist_ee_to_handle"][0].max()))  # the farther finger's distance
        opening = float(info["opening_frac"][0])
        if not close:  # only outward motion counts: a drawer that springs back and forth is not being opened
            self.opened_ungrasped += max(opening - self.opening, 0.0)
        self.opening = opening

    def record(self) -> dict:
        """success, length, ret, opening (final fraction of the travel), reach_cm (the fingers' closest approach to
        the handle's grasp box: the farther finger's distance, 0 when both touch it), grasped (ever around it),
        opened_ungrasped (the share of the travel the drawer moved out in steps that ended with the fingers not
        around the handle) and hooked (that share at least HOOKED_SHARE)."""
        return dict(success=self.success, length=self.length, ret=self.ret, opening=self.opening,
                    reach_cm=self.reach * 100, grasped=self.grasped, opened_ungrasped=self.opened_ungrasped,
                    hooked=self.opened_ungrasped >= HOOKED_SHARE)
