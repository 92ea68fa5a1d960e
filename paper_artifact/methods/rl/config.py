"""The reward and the stopping rule that DQN, A2C and DDPG share, in one place: each method's
config (``DQNConfig``, ``A2CConfig``, ``DDPGConfig``) extends ``RewardStop`` with its own
hyperparameters, so the three are trained on one MDP and stopped by one rule unless a
method's file says otherwise (DQN's shorter minimum before the rule applies is the
released code's)."""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["RewardStop"]


@dataclass(frozen=True)
class RewardStop:
    """The released reward (``rl.env.MissionMDP``) and stop rule (``rl.loop.StopRule``)."""

    reward_scale: float = 10.0    # reward = reward_scale * delivered ...
    success_bonus: float = 100.0  # ... + bonus at completion ...
    oob_penalty: float = 5.0      # ... - penalty for a move out of the area
    cap_reward: bool = False      # True: count only what was really delivered
    conv_min_episodes: int = 10   # the released rule: no stop before this many episodes,
    conv_window: int = 10         # then the mean return over this window ...
    conv_tol: float = 1e-3        # ... moving less than this ...
    conv_patience: int = 5        # ... this many episodes in a row
    high_return: float = 2000.0   # also stop once the window's mean return exceeds this
    high_return_after: int = 100  # ... after this episode index (inf disables)


