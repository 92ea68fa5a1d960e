"""The checks of Sec. IV-V on trained L4V policies, as tidy rows (claims P1-P3).

``adjoint`` holds the mathematics; this module runs it on the committed default-
configuration policies (experiment ``l4v_default``) the way the ``l4v_default``
notebook shows it, so the notebook only displays and plots, and the area's claims
turn the rows into claim values.

* ``gradient_checks`` (P1, Proposition 1): autograd vs the explicit closed-loop adjoint
  vs central finite differences, on the deterministic channel and on one fixed draw of
  the stochastic channel;
* ``growth_tables`` / ``growth_slopes`` (P2, Proposition 2): the open-loop Jacobian
  product and co-state along each executed mission, and their log-log growth order;
* ``descent_checks`` (P3, Theorem 1): one full-gradient step at a grid of step sizes.
"""
from __future__ import annotations

import pandas as pd
import torch

from paper_artifact.world import adjoint
from paper_artifact.world.model import Scenarios, WorldConfig, sample_channel_noise

__all__ = ["CHANNELS", "CHECK_SLOTS", "STEP_RATIOS", "JUDGED_RATIO", "policy", "gradient_checks",
           "growth_tables", "growth_slopes", "descent_checks"]

F64 = torch.float64
CHECK_SLOTS = 40      # slots of the checked objective J (no early stop)
# the deterministic channel, and the stochastic one of Sec. VI-F with one fixed draw
CHANNELS = {"deterministic": {}, "kappa=0.15, K_r=6": {"kappa": 0.15, "rician_k": 6.0}}
# Theorem 1 needs zeta <= 1/L_g, and L_g is unknown, so the step is sized by the first-order
# decrease it predicts: zeta = r J / ||grad J||^2 predicts a decrease of r J.  Steps with
# r <= JUDGED_RATIO are the "small enough" ones the claim is judged on (fixed before any
# result); the larger ones show where "small enough" ends.
STEP_RATIOS = (1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6)
JUDGED_RATIO = 1e-3


def policy(state: dict, i: int, world: WorldConfig):
    """Scenario ``i``'s trained policy (batch of one, float64) from a saved ``policy_state``."""
    from paper_artifact.methods.l4v import policy_from_state
    return policy_from_state({k: v[i:i + 1] for k, v in state.items()}, world, dtype=F64)


def _cases(state, scenarios: Scenarios, world: WorldConfig, cases: int, slots: int):
    """(scenario, channel, policy, scenario, world, noise) for the first ``cases`` scenarios."""
    for i in range(min(cases, len(scenarios))):
        pol, sc = policy(state, i, world), scenarios[i].to(F64)
        for channel, over in CHANNELS.items():
            w = world.replace(**over)
            noise = None if not over else sample_channel_noise(w, 1, slots, seed=i, dtype=F64)
            yield i, channel, pol, sc, w, noise


def gradient_checks(state: dict, scenarios: Scenarios, world: WorldConfig, *, cases: int = 2,
                    slots: int = CHECK_SLOTS, directions: int = 3) -> pd.DataFrame:
    """Proposition 1 on trained policies: one row per (scenario, channel) with J, |grad|,
    the relative difference of autograd and the explicit adjoint (norm of the difference
    over the norm), and the largest relative difference of autograd and central finite
    differences over ``directions`` random directions."""
    rows = []
    for i, channel, pol, sc, w, noise in _cases(state, scenarios, world, cases, slots):
        g_ad, J = adjoint.autograd_gradient(pol, sc, w, slots, noise)
        g_adj, _ = adjoint.closed_loop_gradient(pol, sc, w, slots, noise)
        dirs = torch.randn(directions, g_ad.numel(), generator=torch.Generator().manual_seed(i), dtype=F64)
        fd = adjoint.finite_difference_directional(pol, sc, w, slots, dirs, noise)
        rows.append({"scenario": i, "channel": channel, "J": float(J), "|grad|": float(g_ad.norm()),
                     "max rel. diff AD vs adjoint": float((g_ad - g_adj).norm() / g_ad.norm()),
                     "max rel. diff AD vs FD": float(((dirs @ g_ad - fd).abs() / fd.abs().clamp(min=1e-12)).max())})
    return pd.DataFrame(rows)


def growth_tables(trajectories: dict, completion, scenarios: Scenarios, world: WorldConfig) -> dict:
    """``{scenario: adjoint.growth_table}`` along each executed mission's first half, its
    actions held fixed.  (Over a whole completed mission the product is trivially
    ``[[I, 0], [0, 0]]``: at completion every user's backlog is clipped at zero, which kills
    its derivative; halfway through, users are still being served.)"""
    out = {}
    for i, T in enumerate(int(c) for c in completion):
        T = max(2, T // 2)
        out[i] = adjoint.open_loop_growth(scenarios[i].to(F64), world, trajectories["speed"][i:i + 1, :T].double(),
                                          trajectories["heading"][i:i + 1, :T].double())
    return out


def growth_slopes(tables: dict, k_min: int = 5) -> pd.DataFrame:
    """Per mission: the log-log slope of the product norm and of the co-state norm against
    ``k = T - t`` (over ``k >= k_min``), and how many slots exceed the proof's bounds."""
    tol = 1 + 1e-9          # the bounds are sums of the same norms: equal up to rounding
    return pd.DataFrame([{"scenario": i, "slots": len(g),
                          "product slope": adjoint.loglog_slope(g.k, g.prod_norm, k_min),
                          "co-state slope": adjoint.loglog_slope(g.k, g.costate_norm, k_min),
                          "slots above bound": int(((g.prod_norm > g.prod_bound * tol)
                                                    | (g.costate_norm > g.costate_bound * tol)).sum())}
                         for i, g in tables.items()])


def descent_checks(state: dict, scenarios: Scenarios, world: WorldConfig, *, cases: int = 2,
                   slots: int = CHECK_SLOTS, ratios=STEP_RATIOS) -> pd.DataFrame:
    """Theorem 1's one-step decrease on trained policies: one row per (scenario, channel,
    step) with ``zeta = r J / ||grad||^2``, J before and after the step ``theta - zeta grad``
    (the exact gradient by the explicit adjoint), the guaranteed decrease
    ``zeta/2 ||grad||^2`` and whether ``J_after <= J_before - zeta/2 ||grad||^2`` holds."""
    rows = []
    for i, channel, pol, sc, w, noise in _cases(state, scenarios, world, cases, slots):
        g, J = adjoint.autograd_gradient(pol, sc, w, slots, noise)     # only to size the steps
        zetas = [r * float(J) / float(g.dot(g)) for r in ratios]
        for r, z, (J0, J1, half) in zip(ratios, zetas, adjoint.descent_step_check(pol, sc, w, slots, zetas, noise)):
            rows.append({"scenario": i, "channel": channel, "r": r, "zeta": z, "J before": J0, "J after": J1,
                         "decrease": J0 - J1, "zeta/2 |grad|^2": half, "holds": J1 <= J0 - half,
                         "judged": r <= JUDGED_RATIO})
    return pd.DataFrame(rows)
