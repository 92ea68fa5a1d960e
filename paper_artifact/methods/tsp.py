"""TSP: the classical graph-based planner of the paper's related work (Sec. II, not run
in the paper).  Visit the users in the exact shortest open-path order from the start,
fly straight at v_max to each one, hover there until it is served, move on.

1. Order.  The travelling-salesman open path (start -> every user once, no return)
   on Euclidean distances, solved exactly by the Held-Karp dynamic programme over
   subsets, vectorised over the batch (``held_karp``; ``brute_force_order`` is its test
   oracle).
2. Flight.  A feedback rule on the world model: the target is the first user in that
   order whose backlog is not yet zero; fly straight at it at ``min(v_max, remaining
   distance)`` and hover once there.  Every user is served in every slot (equal split),
   so later users may already be partly or fully served when the AAV arrives; a user
   whose backlog is already zero is skipped.  Rolling this rule through the world model
   (``closed_loop_rollout``) produces the plan, an open-loop control sequence
   ``speed, heading [B, horizon]``.
3. Score.  The plan is executed open-loop with ``world.rollout`` (``execute_plan``, also
   used by ``sca``) and scored with ``mission_metrics``.

"Hovering over" a user: inside the clamp disk ``|q - w_i|^2 <= delta`` user ``i``
already gets its maximal rate ``ln(1 + eta / (sigma2 delta))``, so by default the
approach stops as soon as it reaches the disk (``hover_inside_clamp=True``, radius
``sqrt(delta)`` shrunk by 1e-3 so rounding cannot leave it just outside); this saves
about ``sqrt(delta) / v_max`` = 1.6 slots per user at the default world.  With
``hover_inside_clamp=False`` the AAV flies onto the user itself.

Deviations from the released code (the released code has no TSP planner):
  * The whole method is an addition, named in the paper's related work only, so every
    choice below is ours: exact open-path order on Euclidean distances between the
    start and the users (the graph abstraction ignores the radio: it does not trade
    detours for service on the way), flight at v_max, hover until the user's own
    backlog is exactly zero (backlogs are clipped at 0, so it does reach zero).
  * Approach stops at the clamp disk (see above); documented, switchable.
  * Under fading, the plan is made on the mean channel (xi = 1, ``world.mean_channel()``),
    never on the evaluation draw ``noise``; the tour is then executed as its feedback rule
    (fly to the next unfinished user, hover until its backlog is zero) on the evaluation
    draw, which sees only the current state.  (Open-loop execution of the mean-channel plan
    would stop hovering too early in every fade.)
  * Timing: the planner has no training phase; the per-instance planning time (order
    plus plan rollout, batch time / B) is reported as ``exec_seconds`` (the paper's
    compute table reports solve time of planners in its execution/solve column),
    ``train_seconds = 0``, ``updates = 0``.
"""
from __future__ import annotations

import itertools
import math
import time
from dataclasses import asdict, dataclass, replace

import numpy as np
import torch

from paper_artifact.world.solution import Solution, check_budget, mission_metrics
from paper_artifact.world.model import (Rollout, Scenarios, WorldConfig, closed_loop_rollout,
                                        freeze_after_completion, rollout)
from paper_artifact.methods.spec import Method, replay_executor, validate_config

__all__ = ["TSPConfig", "solve", "held_karp", "brute_force_order", "path_length", "plan",
           "execute_plan"]


@dataclass(frozen=True)
class TSPConfig:
    """Hyperparameters, in one place (the paper has none: see the module docstring)."""

    hover_inside_clamp: bool = True  # stop at the clamp disk: the rate is already maximal there
    max_exact_users: int = 16        # Held-Karp is O(2^K K^2) time and O(2^K K) memory per scenario

    def __post_init__(self):
        validate_config(self, at_least={"max_exact_users": 1})


# ---------------------------------------------------------------------------
# 1. Visiting order
# ---------------------------------------------------------------------------

def _distances(start: np.ndarray, users: np.ndarray):
    d0 = np.linalg.norm(users - start[:, None, :], axis=-1)                # [B,K] start -> user
    D = np.linalg.norm(users[:, :, None, :] - users[:, None, :, :], axis=-1)  # [B,K,K] user -> user
    return d0, D


def path_length(order: np.ndarray, start: np.ndarray, users: np.ndarray) -> np.ndarray:
    """Length of the open path start -> users[order[0]] -> ... for each scenario ``[B]``."""
    pts = np.take_along_axis(users, order[..., None], axis=1)              # [B,K,2]
    pts = np.concatenate((start[:, None, :], pts), 1)
    return np.linalg.norm(pts[:, 1:] - pts[:, :-1], axis=-1).sum(1)


def held_karp(start, users) -> tuple[np.ndarray, np.ndarray]:
    """Exact shortest open path from ``start [B,2]`` through all ``users [B,K,2]``.

    ``cost[S, j]`` = shortest path from the start through the user set ``S`` ending at
    ``j``; ``cost[S, j] = min_{i in S-j} cost[S-j, i] + |w_i - w_j|``.  One Python
    iteration per subset, vectorised over the batch and over ``j``.  Ties go to the
    lowest index, so the result is deterministic.  Returns ``(order [B,K], length [B])``.
    """
    start = np.asarray(start, dtype=np.float64)
    users = np.asarray(users, dtype=np.float64)
    B, K = users.shape[:2]
    d0, D = _distances(start, users)
    full = 1 << K
    cost = np.full((B, full, K), np.inf)
    parent = np.full((B, full, K), -1, dtype=np.int8 if K < 128 else np.int16)
    for j in range(K):
        cost[:, 1 << j, j] = d0[:, j]
    rows = np.arange(B)[:, None]
    for S in range(1, full):
        if S & (S - 1) == 0:
            continue  # singletons are initialised above
        js = np.array([j for j in range(K) if S >> j & 1])
        prev = S ^ (1 << js)                                   # S - {j} for each j
        # cand[b, j, i] = cost[b, S-j, i] + D[b, i, j]; inf where i is not in S-j
        cand = cost[:, prev, :] + D[:, :, js].transpose(0, 2, 1)
        best = cand.argmin(-1)                                 # [B, |js|]
        cost[:, S, js] = np.take_along_axis(cand, best[..., None], -1)[..., 0]
        parent[:, S, js] = best
    last = cost[:, full - 1, :].argmin(-1)
    length = cost[np.arange(B), full - 1, last]
    order = np.empty((B, K), dtype=np.int64)
    S = np.full(B, full - 1)
    j = last
    for k in range(K - 1, -1, -1):
        order[:, k] = j
        i = parent[rows[:, 0], S, j].astype(np.int64)
        S = S ^ (1 << j)
        j = i
    return order, length


def brute_force_order(start, users) -> tuple[np.ndarray, np.ndarray]:
    """The same open path by enumerating all K! orders (the test oracle, K <= 8)."""
    start = np.asarray(start, dtype=np.float64)
    users = np.asarray(users, dtype=np.float64)
    B, K = users.shape[:2]
    perms = np.array(list(itertools.permutations(range(K))))  # [P,K]
    lengths = np.stack([path_length(np.broadcast_to(p, (B, K)), start, users) for p in perms], 1)
    best = lengths.argmin(1)
    return perms[best], lengths[np.arange(B), best]


# ---------------------------------------------------------------------------
# 2. Flight plan
# ---------------------------------------------------------------------------

class TSPPolicy:
    """Feedback rule: fly at the first not-yet-served user of ``order``, hover there."""

    def __init__(self, order: torch.Tensor, world: WorldConfig, hover_inside_clamp: bool):
        self.order, self.world = order, world
        self.stop = math.sqrt(world.delta) * (1.0 - 1e-3) if hover_inside_clamp else 0.0

    def __call__(self, obs: torch.Tensor) -> dict:
        N = self.world.num_users
        rel = obs[:, 2:2 + 2 * N].reshape(-1, N, 2)            # w_i - q
        d = obs[:, 2 + 2 * N:]
        pending = torch.gather(d, 1, self.order) > 0            # in visiting order
        first = pending.to(torch.int8).argmax(1)                # first pending (0 if none)
        target = torch.gather(self.order, 1, first[:, None])[:, 0]
        vec = rel[torch.arange(rel.shape[0]), target]           # [B,2]
        dist = torch.linalg.vector_norm(vec, dim=-1)
        speed = (dist - self.stop).clamp(min=0.0, max=self.world.v_max)
        speed = torch.where(pending.any(1), speed, torch.zeros_like(speed))
        return {"speed": speed, "heading": torch.atan2(vec[:, 1], vec[:, 0])}


def plan(scenarios: Scenarios, world: WorldConfig, *,
         hover_inside_clamp: bool = True, max_exact_users: int = 16):
    """The TSP plan on the mean channel: ``(speed, heading [B, horizon], order [B,K], tour_length [B])``."""
    scenarios.check_world(world)
    K = world.num_users
    if K > max_exact_users:
        raise ValueError(f"tsp: exact Held-Karp order for K={K} users exceeds max_exact_users="
                         f"{max_exact_users} (O(2^K K^2)); raise it if you have the memory")
    order, length = held_karp(scenarios.start.double().numpy(), scenarios.users.double().numpy())
    order = torch.as_tensor(order)
    policy = TSPPolicy(order, world, hover_inside_clamp)
    with torch.no_grad():
        _, acts = closed_loop_rollout(policy, scenarios, world.mean_channel())
    return acts["speed"], acts["heading"], order, torch.as_tensor(length)


# ---------------------------------------------------------------------------
# 3. Open-loop execution on the world model (shared with ``sca``)
# ---------------------------------------------------------------------------

def execute_plan(scenarios: Scenarios, world: WorldConfig, speed: torch.Tensor, heading: torch.Tensor,
                 noise: torch.Tensor | None = None) -> tuple[Rollout, dict]:
    """Execute controls ``[B, T<=horizon]`` open-loop with ``world.rollout``, padded with
    hovering to the horizon; from its completion slot on a mission is frozen at its final
    state (like ``closed_loop_rollout``).  Returns the rollout and the executed controls."""
    B, T = speed.shape
    H = world.horizon
    if T > H:
        raise ValueError(f"execute_plan: plan of {T} slots exceeds the horizon {H}")
    speed = torch.cat((speed, speed.new_zeros(B, H - T)), 1)
    heading = torch.cat((heading, heading[:, -1:].expand(B, H - T)), 1)
    with torch.no_grad():
        roll = rollout(scenarios, world, speed, heading, noise=None if noise is None else noise[:, :H])
    roll, speed = freeze_after_completion(roll, speed, world)
    return roll, {"speed": speed, "heading": heading}


def solve(scenarios: Scenarios, world: WorldConfig, *, seed: int, first: int = 0,
          noise: torch.Tensor | None = None, progress: bool = False, **budget) -> Solution:
    """Plan and execute the TSP tour for every scenario.  The method is deterministic:
    ``seed`` is accepted for the common interface and unused."""
    check_budget("tsp", budget, TSPConfig)
    cfg = replace(TSPConfig(), **budget)
    B = len(scenarios)
    t0 = time.perf_counter()
    speed, heading, order, length = plan(scenarios, world, **asdict(cfg))
    plan_seconds = (time.perf_counter() - t0) / B
    if world.deterministic_channel:
        roll, acts = execute_plan(scenarios, world, speed, heading)
    else:
        with torch.no_grad():
            roll, acts = closed_loop_rollout(TSPPolicy(order, world, cfg.hover_inside_clamp),
                                             scenarios, world, noise=noise)
    metrics = mission_metrics(scenarios, world, roll, train_seconds=0.0, exec_seconds=plan_seconds,
                              updates=0, noise=noise, first=first)
    metrics["tour_length"] = length.numpy()
    return Solution(method="tsp", metrics=metrics,
                    trajectories={"positions": roll.positions, "backlog": roll.backlog, **acts},
                    history={}, policy=order)


METHOD = Method(
    name="tsp", label="TSP", config=TSPConfig, solve=solve, execute=replay_executor, role="extra",
    trained=False, color="tab:gray", marker="h", fast=True, columns=("tour_length",))
