"""The variants of the paper's Table I, named once: how a skill reaches the drawer (the floating gripper itself,
or the robot tracking it) and what it sees (the true object state, or the vision estimate); and the baselines
that control the robot directly. Everything that needs to know what a variant is (the command line, the
pipeline, eval and the report) asks this registry; nothing else parses a variant's name."""

from __future__ import annotations

from dataclasses import dataclass

from decoup.artifacts import IL_POLICY, POLICY, VISION

SKILL, SAC_ROBOT, IL = "skill", "sac-robot", "il"  # what acts: the decoupled skill, SAC on the robot, train-il's


@dataclass(frozen=True)
class Variant:
    name: str
    body: str  # "ee": the floating gripper; "robot": the robot
    state: str  # "truth": the simulator's object state; "vision": the PointNet ensembles'
    policy: str  # SKILL | SAC_ROBOT | IL
    algo: str = ""  # IL: train-il's il.algo
    # Training settings that make the variant, over its recipe's (SAC-robot as the paper ran it: no demonstrations)
    training: tuple[tuple[str, object], ...] = ()

    def trained_as(self, training: dict) -> bool:
        """Whether a policy trained with `training` (dotted keys: its values) is this variant's."""
        return all(training.get(k) == v for k, v in self.training)

    @property
    def tracked(self) -> bool:
        """The robot follows the floating gripper through the whole-body controller."""
        return self.body == "robot" and self.policy == SKILL

    @property
    def vision(self) -> bool:
        return self.state == "vision"

    @property
    def on_robot(self) -> bool:
        return self.body == "robot"

    @property
    def consumes(self) -> tuple[str, ...]:
        """The artifact kinds its evaluation reads."""
        return (IL_POLICY,) if self.policy == IL else (POLICY, VISION) if self.vision else (POLICY,)

    def eval_overrides(self) -> dict[str, str]:
        """The eval settings that make this variant (the artifacts it reads are added by the caller)."""
        return {"eval.agent": self.body, "eval.state": self.state}


REGISTRY: dict[str, Variant] = {v.name: v for v in (
    Variant("ee-s", "ee", "truth", SKILL),
    Variant("robot-s", "robot", "truth", SKILL),
    Variant("ee-v", "ee", "vision", SKILL),
    Variant("robot-v", "robot", "vision", SKILL),
    # SAC on the robot: as the paper ran it (no demonstrations), and with the recipe's oracle demonstrations
    # performed by the robot through the whole-body QP (a stronger baseline, the recipe's own SAC).
    Variant("sac-robot", "robot", "truth", SAC_ROBOT, training=(("rl.demo_episodes", 0),)),
    Variant("sac-robot+demos", "robot", "truth", SAC_ROBOT),
    Variant("bc-robot", "robot", "truth", IL, "bc"),
    Variant("bcq-robot", "robot", "truth", IL, "bcq"),
)}


def get(name: str) -> Variant:
    return REGISTRY[name]


def identify(body: str, state: str, policy: str, algo: str = "", training: dict | None = None) -> Variant:
    """The variant an evaluation is, from what it ran: its body and state source (eval.agent, eval.state), what
    acted, for IL the algorithm, and for SAC-robot the policy's training settings (dotted keys; the first variant
    whose `training` they satisfy)."""
    for v in REGISTRY.values():
        if v.policy == policy and (v.algo == algo if policy == IL else
                                   v.state == state and (policy == SAC_ROBOT and v.trained_as(training or {})
                                                         or policy == SKILL and v.body == body)):
            return v
    raise KeyError(f"no variant acts with {policy} {algo} on {body} from {state}")


VARIANTS = tuple(REGISTRY)
TRACKED = tuple(n for n, v in REGISTRY.items() if v.tracked)
VISION_VARIANTS = tuple(n for n, v in REGISTRY.items() if v.vision)
TRUE_STATE_SKILL = tuple(n for n, v in REGISTRY.items() if v.policy == SKILL and not v.vision)
IL_VARIANTS = tuple(n for n, v in REGISTRY.items() if v.policy == IL)
ON_ROBOT = tuple(n for n, v in REGISTRY.items() if v.on_robot)
SAC_ROBOT_VARIANTS = tuple(n for n, v in REGISTRY.items() if v.policy == SAC_ROBOT)


def training_of(rl: dict) -> dict:
    """The dotted training settings `identify` reads, from a policy's rl section."""
    return {f"rl.{k}": rl.get(k) for k in {k.split(".", 1)[1] for v in REGISTRY.values() for k, _ in v.training}}
