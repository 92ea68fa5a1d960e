"""SCA: successive convex approximation of (P3), the classical model-based optimiser of
the paper's related work (Sec. II, not run in the paper), started from the TSP plan.

Problem, for one scenario over a fixed horizon ``T`` (post-move convention: the slot-t
move reaches ``q[t+1]``, which serves slot t):

    min   sum_{t=1..T} sum_i d_i[t]
    s.t.  |q[t] - q[t-1]| <= v_max,  q[0] = start
          d_i[t] >= d_i[t-1] - tau r_i[t],  d_i[t] >= 0,  d_i[0] = D_i
          r_i[t] <= R_i(q[t])                       (the true rate: non-convex)

``R_i(q) = g_ti(z) = ln(1 + c_ti / max(z, delta)^(nu/2))`` with ``z = |q - w_i|^2`` and
``c_ti = eta xi_i[t] / sigma2``.  On ``z >= delta`` the function ``g`` is convex and
decreasing in ``z``, so its tangent at ``z0 >= delta`` under-estimates it there; below
``delta`` it is the constant ``g(delta)``, which the tangent may exceed.  The
surrogate is therefore

    r_i[t] <= min( g(z0) + g'(z0) (z - z0),  g(delta) ),   z0 = max(|q^k[t] - w_i|^2, delta)

a global under-estimator of ``R_i`` that is tight at the current iterate ``q^k`` (where
``z0 < delta`` the tangent is taken at ``delta`` itself and the cap is the active
piece).  With ``-g'(z0) >= 0`` and ``z = |q - w_i|^2`` convex in ``q`` (written as an
epigraph variable ``z >= |q - w_i|^2``) the surrogate is concave in ``q``, so every
subproblem is a convex SOCP.  Because the surrogate is tight at ``q^k`` and
under-estimates everywhere, the previous iterate stays feasible and the surrogate
objective is non-increasing (a majorisation-minimisation scheme).  Iterate until it
improves by less than ``rel_tol`` (relative), at most ``max_iters`` times.

Every iterate, the TSP start included, is executed on the true world model
(``world.rollout`` with speed/heading recovered from the positions, speed clipped at
v_max against solver round-off, hovering after the plan) and the best one is returned
(fewest completion slots, then smallest backlog area), so SCA is never worse than its
TSP start in completion slots.

Deviations from the released code (the released code has no SCA, so every choice
below is ours):
  * Horizon ``T_sca = min(T_tsp + extra_slots, horizon)``, ``T_tsp`` the TSP plan's
    completion slot: long enough for the start to be feasible, short enough to keep
    each SOCP small.  When the TSP start completes, the terminal constraint
    ``sum_i d_i[T] <= max(done_threshold / 2, start's d[T])`` (below the success
    threshold) keeps every iterate a completing plan, since the surrogate backlog
    bounds the true one from above; the start satisfies it, so the first step is
    monotone too (hovering ``extra_slots`` slots after completion usually drives its
    backlog to exactly 0).  When the start does not complete, ``T = horizon`` and there
    is no terminal constraint.
  * The objective is the pure summed backlog of (P3) (no smoothness/energy term).
  * One cvxpy problem per scenario with the linearisation as parameters, solved with
    Clarabel, scenarios in a loop.  Small problems (``T*N <= dpp_max_size``) are
    compiled once (DPP) and re-solved; larger ones are re-canonicalised every
    iteration, because DPP compile time grows about quadratically in ``T*N``.
    Stacking the scenarios into one block-separable problem was measured 4.4x slower (3 default scenarios, 5 iterations: 7.7 s against 1.7 s, with ~1 GB of
    memory for the compiled DPP problem; 10 scenarios ran out of memory).
  * Under fading the TSP start, the surrogate and the choice of the best iterate all use
    the mean channel (xi = 1, ``world.mean_channel()``); the evaluation draw ``noise`` is
    used only to score the chosen plan, executed open-loop.
  * Timing: ``train_seconds = 0``; ``exec_seconds`` = per-instance solve time (its
    share of the batched TSP start and of the batched scoring, plus its own SCA loop);
    ``updates`` = number of convex subproblems solved.
  * The method is deterministic; ``seed`` is accepted for the common interface and unused.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import cvxpy as cp
import numpy as np
import torch

from paper_artifact.world.solution import Solution, check_budget, mission_metrics
from paper_artifact.world.model import Scenarios, WorldConfig, completion_slots
from paper_artifact.methods import tsp
from paper_artifact.methods.spec import Method, replay_executor, validate_config

__all__ = ["SCAConfig", "SCAProblem", "solve", "rate_lower_bound", "positions_to_controls"]


@dataclass(frozen=True)
class SCAConfig:
    """Hyperparameters, in one place (the paper has none: see the module docstring)."""

    max_iters: int = 30        # convex subproblems per scenario
    rel_tol: float = 1e-4      # stop when the surrogate improves by less than this (relative)
    extra_slots: int = 2       # T_sca = T_tsp + extra_slots (capped at the world horizon)
    solver: str = "CLARABEL"   # any installed cvxpy conic solver that handles SOCPs
    dpp_max_size: int = 400    # compile once (DPP) if T*N <= this, else recompile per iteration

    def __post_init__(self):
        installed = cp.installed_solvers()
        if self.solver not in installed:         # say why, before the generic check
            raise ValueError(f"SCAConfig.solver {self.solver!r} is not installed; installed: {', '.join(installed)}")
        validate_config(self, at_least={"max_iters": 1}, choices={"solver": installed})


# ---------------------------------------------------------------------------
# The rate and its tangent lower bound (numpy, float64)
# ---------------------------------------------------------------------------

def _rate(z, c, world: WorldConfig):
    return np.log1p(c / np.maximum(z, world.delta) ** (world.nu / 2))


def rate_lower_bound(z0, c, world: WorldConfig):
    """Tangent of ``g(z) = ln(1 + c / z^p)`` (``p = nu/2``) at ``max(z0, delta)``:
    returns ``(a, b)`` with ``g(z) >= min(a - b z, g(delta))`` for all ``z >= 0``, ``b >= 0``."""
    p = world.nu / 2
    z0 = np.maximum(z0, world.delta)
    b = c * p / (z0 ** (p + 1) + c * z0)              # -g'(z0)
    a = np.log1p(c / z0 ** p) + b * z0
    return a, b


def _backlog(positions, users, demand, c, world: WorldConfig):
    """``d[1..T]`` of the world recursion at ``positions [T,2]`` (q[1..T]), float64."""
    z = ((positions[:, None, :] - users[None]) ** 2).sum(-1)
    rate = _rate(z, c, world)
    d, out = demand.copy(), []
    for r in rate:
        d = np.maximum(d - world.tau * r, 0.0)
        out.append(d)
    return np.stack(out)


# ---------------------------------------------------------------------------
# One scenario's convex subproblem (compiled once, re-solved per iteration)
# ---------------------------------------------------------------------------

class SCAProblem:
    """The SOCP of one scenario with the linearisation ``(a, b) [T,N]`` as parameters."""

    def __init__(self, users, demand, start, c, world: WorldConfig, T: int, terminal: float | None):
        N = users.shape[0]
        self.users, self.demand, self.c, self.world = users, demand, c, world
        self.q = cp.Variable((T, 2))                  # q[1..T]
        self.d = cp.Variable((T, N), nonneg=True)     # d[1..T]
        r = cp.Variable((T, N))                       # surrogate rate of each slot
        z = cp.Variable((T, N))                       # epigraph of |q[t] - w_i|^2
        self.a = cp.Parameter((T, N))
        self.b = cp.Parameter((T, N), nonneg=True)
        g_delta = _rate(np.zeros((T, N)), c, world)   # the cap g(delta)
        ones = np.ones((T, 1))
        prev = cp.vstack((start[None, :], self.q[:-1]))
        d_prev = cp.vstack((demand[None, :], self.d[:-1]))
        cons = [cp.norm(self.q - prev, 2, axis=1) <= world.v_max,
                self.d >= d_prev - world.tau * r,
                r <= self.a - cp.multiply(self.b, z),
                r <= g_delta]
        cons += [z[:, i] >= cp.sum(cp.square(self.q - ones @ users[i:i + 1]), axis=1) for i in range(N)]
        if terminal is not None:  # bound on the final total backlog
            cons.append(cp.sum(self.d[-1]) <= terminal)
        self.problem = cp.Problem(cp.Minimize(cp.sum(self.d)), cons)

    def linearise(self, positions):
        z0 = ((positions[:, None, :] - self.users[None]) ** 2).sum(-1)
        self.a.value, self.b.value = rate_lower_bound(z0, self.c, self.world)

    def solve(self, solver: str, dpp: bool = True):
        # DPP compiles the parameterised problem once, but its compile time grows about
        # quadratically in T*N (0.1 s at T*N=160, 7 s at 1140); without DPP every solve
        # re-canonicalises the problem with the parameters as constants (0.04-0.1 s).
        value = self.problem.solve(solver=solver, ignore_dpp=not dpp)
        ok = self.problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and self.q.value is not None
        return ok, value, (self.q.value.copy() if ok else None)


def positions_to_controls(positions: torch.Tensor, start: torch.Tensor, v_max: float):
    """``q[1..T] [B,T,2]`` -> ``speed, heading [B,T]`` (speed clipped at v_max)."""
    steps = positions - torch.cat((start[:, None, :], positions[:, :-1]), 1)
    speed = torch.linalg.vector_norm(steps, dim=-1).clamp(max=v_max)
    return speed, torch.atan2(steps[..., 1], steps[..., 0])


def solve(scenarios: Scenarios, world: WorldConfig, *, seed: int, first: int = 0,
          noise: torch.Tensor | None = None, progress: bool = False, **budget) -> Solution:
    """SCA from the TSP start for every scenario (a loop of per-scenario SOCPs), the best
    iterate of each executed on the world model."""
    check_budget("sca", budget, SCAConfig)
    scenarios.check_world(world)
    cfg = replace(SCAConfig(), **budget)
    B, N, H = len(scenarios), world.num_users, world.horizon
    t0 = time.perf_counter()
    plan_world = world.mean_channel()          # never the evaluation draw
    speed0, heading0, _, _ = tsp.plan(scenarios, plan_world)
    start_roll, _ = tsp.execute_plan(scenarios, plan_world, speed0, heading0)
    T_tsp = completion_slots(start_roll.backlog, world)
    tsp_done = start_roll.backlog[:, 1:].sum(-1).lt(world.done_threshold).any(1)
    shared = (time.perf_counter() - t0) / B

    xi = None
    users = scenarios.users.double().numpy()
    demand = scenarios.demand.double().numpy()
    start = scenarios.start.double().numpy()
    surrogate = np.full((B, cfg.max_iters + 1), np.nan)
    own = np.zeros(B)
    iterates, horizons, iters = [], [], np.zeros(B, dtype=np.int64)
    bar = _progress(B, progress)
    for b in range(B):
        t1 = time.perf_counter()
        T = min(int(T_tsp[b]) + cfg.extra_slots, H) if bool(tsp_done[b]) else H
        c = world.eta / world.sigma2 * (np.ones((T, N)) if xi is None else xi[b, :T].numpy())
        q = start_roll.positions[b, 1:T + 1].double().numpy()
        d0 = _backlog(q, users[b], demand[b], c, world)
        surrogate[b, 0] = d0.sum()                                        # tight at the start
        terminal = max(0.5 * world.done_threshold, float(d0[-1].sum()))
        if not (bool(tsp_done[b]) and terminal < world.done_threshold):
            terminal = None
        prob = SCAProblem(users[b], demand[b], start[b], c, world, T, terminal)
        path = [q]
        for k in range(cfg.max_iters):
            prob.linearise(q)
            ok, value, q_new = prob.solve(cfg.solver, dpp=T * N <= cfg.dpp_max_size)
            if not ok:
                break
            surrogate[b, k + 1] = value
            path.append(q_new)
            q = q_new
            iters[b] += 1
            prev = surrogate[b, k]
            if prev - value <= cfg.rel_tol * abs(prev):
                break
        iterates.append(path)
        horizons.append(T)
        own[b] = time.perf_counter() - t1
        bar.update(1)
    bar.close()

    # Score every iterate of every scenario on the world model in one batched rollout.
    t2 = time.perf_counter()
    rows = [b for b in range(B) for _ in iterates[b]]
    plans = torch.zeros(len(rows), H, 2, dtype=torch.float64)
    for r, (b, k) in enumerate((b, k) for b in range(B) for k in range(len(iterates[b]))):
        T = horizons[b]
        plans[r, :T] = torch.as_tensor(iterates[b][k])
        plans[r, T:] = plans[r, T - 1]                                   # hover after the plan
    rows = torch.as_tensor(rows)
    speed, heading = positions_to_controls(plans, scenarios.start[rows].double(), world.v_max)
    dtype = scenarios.dtype
    sub = scenarios[rows]
    roll, _ = tsp.execute_plan(sub, plan_world, speed.to(dtype), heading.to(dtype))
    slots = completion_slots(roll.backlog, world).double()
    area = roll.backlog[:, 1:].double().sum((1, 2))
    score = slots * 1e6 + area / area.max().clamp(min=1e-12)             # lexicographic
    best = torch.stack([torch.argmin(torch.where(rows == b, score, torch.full_like(score, math.inf)))
                        for b in range(B)])
    completion_hist = torch.full((B, cfg.max_iters + 1), math.nan, dtype=torch.float64)
    for b in range(B):
        sel = (rows == b).nonzero().squeeze(1)
        completion_hist[b, :len(sel)] = slots[sel]
    shared += (time.perf_counter() - t2) / B

    roll, acts = tsp.execute_plan(scenarios, world, speed[best].to(dtype), heading[best].to(dtype), noise)
    best_iter = best - torch.as_tensor([int((rows < b).sum()) for b in range(B)])
    metrics = mission_metrics(scenarios, world, roll, train_seconds=0.0,
                              exec_seconds=torch.as_tensor(own + shared), updates=torch.as_tensor(iters),
                              noise=noise, first=first)
    metrics["sca_horizon"] = horizons
    metrics["best_iterate"] = best_iter.numpy()
    metrics["start_completion"] = T_tsp.numpy()
    used = int(iters.max()) + 1
    return Solution(method="sca", metrics=metrics,
                    trajectories={"positions": roll.positions, "backlog": roll.backlog, **acts},
                    history={"surrogate": torch.as_tensor(surrogate[:, :used]),
                             "completion": completion_hist[:, :used]},
                    policy=None)


def _progress(total, enabled):
    from tqdm.auto import tqdm
    return tqdm(total=total, desc="sca scenarios", disable=not enabled, leave=False)


METHOD = Method(
    name="sca", label="SCA", config=SCAConfig, solve=solve, execute=replay_executor, role="extra",
    trained=False, color="tab:olive", marker="*", fast=True,
    columns=("best_iterate", "sca_horizon", "start_completion"),
    budgets={"smoke": {"max_iters": 3}, "quick": {"max_iters": 3}})
