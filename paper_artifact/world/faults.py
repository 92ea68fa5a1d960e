"""Observation faults at deployment (paper Sec. VI-J, Fig. stress b).

A fault changes only what the policy *sees*; the world keeps evolving on the true state
(``world.closed_loop_rollout(..., observe_fn=faults)``), so service, dynamics and the
success test are never affected directly.  The faults of the paper's panel, as read in
the README (Fig. 6 section):

* ``user_bias``: a constant offset ``b_i ~ N(0, std^2 I_2)`` on each observed user
  location, drawn once per rollout: the policy sees ``w_i + b_i - q`` instead of ``w_i - q``
  (users stay identified, their positions are off);
* ``mask``: for each user and slot independently, with probability ``p`` the observed
  backlog keeps its previous observed value, otherwise it is the true ``d_i[t]``;
  ``d_hat[0] = D``;
* ``aav_bias`` (a second variant, not in the paper): a GPS-type offset ``b ~ N(0, std^2 I_2)``
  on the AAV's own position, drawn once per rollout: the policy sees ``q + b`` and
  ``w_i - (q + b)``.

Every fault is drawn in advance from the ``observation`` stream, one counter-based draw
per (seed, trial, rollout, kind): a condition that uses a fault gets the same ``b`` or the
same masks as every other condition that uses it ("both" has exactly the offsets of
"location bias" and the masks of "masking"), whatever else it uses.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from paper_artifact.world.scenarios import _STREAMS
from paper_artifact.world.model import WorldConfig, observe

__all__ = ["KINDS", "ObservationFaults", "check", "draw"]

KINDS = ("user_bias", "mask", "aav_bias")   # the index of a kind is its sub-stream


@dataclass(frozen=True)
class ObservationFaults:
    """Pre-drawn faults of a batch of rollouts, used as ``observe_fn``: ``user_bias
    [B,N,2]``, ``aav_bias [B,2]``, ``mask [B,T,N]`` (True: the backlog update is lost);
    None for a fault not applied."""

    user_bias: torch.Tensor | None = None
    aav_bias: torch.Tensor | None = None
    mask: torch.Tensor | None = None

    def __call__(self, t: int, q: torch.Tensor, rel: torch.Tensor, d: torch.Tensor, prev):
        q_seen, rel_seen = q, rel                     # rel = w - q
        if self.aav_bias is not None:
            q_seen = q + self.aav_bias
            rel_seen = rel_seen - self.aav_bias.unsqueeze(-2)
        if self.user_bias is not None:
            rel_seen = rel_seen + self.user_bias
        d_seen = d
        if self.mask is not None and prev is not None:   # d_hat[0] = D: nothing to keep at t = 0
            d_seen = torch.where(self.mask[:, t], prev[..., -d.shape[-1]:], d)
        return observe(q_seen, rel_seen, d_seen)


def check(kinds, bias_std: float = 0.30, mask_prob: float = 0.5) -> tuple:
    """``kinds`` as a tuple; an unknown kind, a negative std or a probability outside [0, 1]
    is an error naming it."""
    if isinstance(kinds, str):
        raise ValueError(f"faults: kinds must be a list of fault names, got the string {kinds!r}")
    kinds = tuple(kinds)
    bad = [k for k in kinds if k not in KINDS]
    if bad:
        raise ValueError(f"faults: unknown fault kind(s) {bad}; valid: {', '.join(KINDS)}")
    for name, v, ok in (("bias_std", bias_std, lambda x: 0 <= x < math.inf),
                        ("mask_prob", mask_prob, lambda x: 0 <= x <= 1)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not ok(v):
            raise ValueError(f"faults: {name} out of range, got {v!r}")
    return kinds


def _rng(seed: int, trial: int, rollout: int, kind: str) -> np.random.Generator:
    return np.random.default_rng([int(seed), _STREAMS["observation"], int(trial), int(rollout),
                                  KINDS.index(kind)])


def draw(kinds, world: WorldConfig, seed: int, trials: list, rollouts, *, bias_std: float = 0.30,
         mask_prob: float = 0.5, slots: int | None = None, dtype=torch.float32) -> ObservationFaults | None:
    """The faults ``kinds`` of one rollout per row: row ``k`` is trial ``trials[k]``'s
    evaluation rollout ``rollouts[k]`` (an int: the same rollout for every row).  ``kinds``
    empty: None (the true observation)."""
    kinds = check(kinds, bias_std, mask_prob)
    if not kinds:
        return None
    trials = [int(i) for i in trials]
    rollouts = [rollouts] * len(trials) if isinstance(rollouts, (int, np.integer)) else list(rollouts)
    if len(rollouts) != len(trials):
        raise ValueError(f"faults: {len(rollouts)} rollout indices for {len(trials)} trials")
    N, T = world.num_users, slots or world.horizon
    out = {}
    if "user_bias" in kinds:
        out["user_bias"] = np.stack([bias_std * _rng(seed, i, r, "user_bias").standard_normal((N, 2))
                                     for i, r in zip(trials, rollouts)])
    if "aav_bias" in kinds:
        out["aav_bias"] = np.stack([bias_std * _rng(seed, i, r, "aav_bias").standard_normal(2)
                                    for i, r in zip(trials, rollouts)])
    if "mask" in kinds:
        out["mask"] = np.stack([_rng(seed, i, r, "mask").random((T, N)) < mask_prob
                                for i, r in zip(trials, rollouts)])
    return ObservationFaults(**{k: torch.as_tensor(v) if k == "mask" else torch.as_tensor(v, dtype=dtype)
                                for k, v in out.items()})
