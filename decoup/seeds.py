"""Reset seeds, one function per purpose, in ranges that never meet.

A reset seed fixes an episode's cabinet draw, target drawer, start pose and physics randomization. Evaluation
and the data a model learns from or is measured on must never share one: a held-out vision dataset recorded on
the episodes an evaluation later runs would measure the ensembles on scenes they were tuned on.

    evaluation        [0, 1e9)       seed s, episode i < 100,000:  s * 100,000 + i; `decoup oracle` (an
                                     evaluation of the scripted opener) numbers its episode e on cabinet c
                                     as i = c * 1,000 + e
    collect           [1e9, 2e9)     seed s, episode e < 100,000:  1e9 + s * 100,000 + e
    SAC's monitoring  [2e9, 3e9)     train-rl's periodic evaluation on the training cabinets
    demonstrations    [3e9, 4e9)     train-rl's oracle demonstrations

Seeds s run from 0 to MAX_SEED, so every range stays below 2**32 (numpy's limit).
"""

from __future__ import annotations

MAX_SEED = 9_999
EPISODES_PER_SEED = 100_000  # evaluation and collection episodes per seed at most
_BLOCK = 1_000_000_000


def _seed(purpose: int, seed: int, i: int) -> int:
    if not 0 <= seed <= MAX_SEED or not 0 <= i < EPISODES_PER_SEED:
        raise ValueError(f"seed {seed} or episode {i} out of range")
    return purpose * _BLOCK + seed * EPISODES_PER_SEED + i


def evaluation(seed: int, episode: int) -> int:
    """`decoup eval`'s episode `episode` of evaluation seed `seed`."""
    return _seed(0, seed, episode)


def oracle(seed: int, cabinet: int, episode: int) -> int:
    """`decoup oracle`'s episode `episode` on the split's cabinet number `cabinet` (< 100; episode < 1,000)."""
    if not 0 <= episode < 1000:
        raise ValueError(f"oracle episode {episode} out of range")
    return evaluation(seed, cabinet * 1000 + episode)


def collect(seed: int, episode: int) -> int:
    """`decoup collect`'s episode `episode` of a run with top-level seed `seed`."""
    return _seed(1, seed, episode)


def monitoring(seed: int) -> int:
    """The first reset seed of train-rl's periodic evaluations (episode i uses this + i)."""
    return _seed(2, seed, 0)


def demonstrations(seed: int) -> int:
    """The first reset seed of train-rl's oracle demonstrations (episode i uses this + i)."""
    return _seed(3, seed, 0)
