"""Differentiable MPC: receding-horizon shooting on the same world model as L4V (paper
Sec. VI-B: "at each slot it optimizes an H_p-step sequence, executes the first action,
and re-solves"; horizon 15, 25 inner Adam steps at learning rate 0.05).

At every slot ``t`` and for every unfinished scenario at once:

1. the plan ``u[t..t+H_p-1]`` is parameterised by free reals ``(z_v, theta)``: speed
   ``v = v_max sigmoid(z_v)`` (always feasible) and an *unbounded* heading ``theta``
   (cos/sin are periodic, so no bound is needed; ``pi tanh`` would put a wall at
   ``+-pi`` that a warm-started plan pointing west could not turn through, and would
   flatten the gradient near it);
2. the window cost ``J_t = sum_{s=1..H_p} sum_i d_i[t+s]`` (post-update backlog, exactly
   the per-slot term of (P3)) is evaluated with ``world.rollout`` from the current state
   ``(q[t], d[t])`` and minimised by 25 Adam steps (lr 0.05) over the ``[B, H_p]``
   controls of all live scenarios together; Adam is elementwise, so each scenario's
   plan evolves exactly as if it were solved alone;
3. the first action is executed on the world model, and the plan, shifted by one slot
   with its last action repeated, warm-starts the next solve.

The controller is a feedback policy ``obs -> action``, executed with
``closed_loop_rollout``; a scenario that has finished is frozen there and is no longer
optimised.  ``history`` records the window cost at the first and the last inner step
of every solve (``window_first``, ``window_last`` ``[B, slots]``).

Deviations from the released code (the released code has no MPC at all, so every
choice below is ours, made where the paper's one-sentence description is silent):
  * Window cost: the sum of post-update total backlog over the window, unnormalised
    and without the L4V smoothness/position/pre-activation terms (the cost of (P3)).
  * Parameterisation: speed ``v_max sigmoid``, unbounded heading (see above).
  * Initial plan (first slot only): head straight at the user with the largest
    backlog at ``0.95 v_max`` (speed logit ``logit(0.95)``, since the sigmoid cannot
    reach ``v_max`` itself), every slot of the window the same.  Later solves are warm
    started from the shifted previous plan.
  * The Adam moments are reset at every solve (a fresh 25-step optimiser per slot).
  * Under fading the window model plans on the mean channel (xi = 1,
    ``world.mean_channel()``), never on the evaluation draw ``noise``; only the executed
    closed loop (which re-plans from the observed state every slot) sees that draw.
  * Timing: MPC has no training phase; its whole compute happens online, so
    ``train_seconds = 0`` and ``exec_seconds`` = total closed-loop time (all solves plus
    execution) / B, the per-instance solve time the paper's compute table reports.
    ``updates`` = number of solves (slots executed) of the scenario.
  * The method is deterministic; ``seed`` is accepted for the common interface and unused.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import torch

from paper_artifact.world.solution import Solution, check_budget, mission_metrics
from paper_artifact.world.model import Scenarios, WorldConfig, closed_loop_rollout, rollout
from paper_artifact.methods.spec import Method, validate_config

__all__ = ["MPCConfig", "MPCController", "solve"]


@dataclass(frozen=True)
class MPCConfig:
    """Hyperparameters, in one place; defaults are the paper's (Sec. VI-B)."""

    horizon: int = 15           # H_p, slots per window
    inner_steps: int = 25       # Adam steps per solve
    lr: float = 0.05            # Adam learning rate
    init_speed_frac: float = 0.95  # initial plan speed as a fraction of v_max (sigmoid < 1)

    def __post_init__(self):
        validate_config(self, at_least={"horizon": 1, "inner_steps": 1}, positive=("lr",), finite=("lr",),
                        open_unit=("init_speed_frac",))


class MPCController:
    """The receding-horizon controller as a feedback policy ``obs [B,3N+2] -> action``.

    It keeps the warm-start plan ``(z_v, theta) [B, H_p]`` of every scenario and a
    per-scenario slot counter.  Scenarios that have finished (total backlog below the
    success threshold, the same test ``closed_loop_rollout`` uses) are skipped.
    """

    def __init__(self, scenarios: Scenarios, world: WorldConfig, cfg: MPCConfig,
                 noise: torch.Tensor | None = None, slots: int | None = None):
        self.scenarios, self.world, self.cfg, self.noise = scenarios, world, cfg, noise
        B = len(scenarios)
        slots = world.horizon if slots is None else slots
        self.z_v = None                                     # set at the first call
        self.theta = None
        self.t = 0
        self.solves = torch.zeros(B, dtype=torch.int64)
        self.window_first = torch.full((B, slots), math.nan, dtype=torch.float64)
        self.window_last = torch.full((B, slots), math.nan, dtype=torch.float64)

    def _initial_plan(self, q, d):
        users = self.scenarios.users
        target = d.argmax(-1)                               # largest backlog
        vec = users[torch.arange(len(users)), target] - q
        theta0 = torch.atan2(vec[:, 1], vec[:, 0])
        f = self.cfg.init_speed_frac
        H = self.cfg.horizon
        self.z_v = torch.full((len(users), H), math.log(f / (1 - f)), dtype=q.dtype)
        self.theta = theta0[:, None].expand(-1, H).clone()

    def _window_noise(self, idx):
        if self.noise is None:
            return None
        H, T = self.cfg.horizon, self.noise.shape[1]
        steps = torch.arange(self.t, self.t + H).clamp(max=T - 1)
        return self.noise[idx][:, steps]

    def __call__(self, obs: torch.Tensor) -> dict:
        world = self.world
        N = world.num_users
        q, d = obs[:, :2], obs[:, -N:]
        if self.z_v is None:
            self._initial_plan(q, d)
        live = (d.sum(-1) >= world.done_threshold).nonzero().squeeze(1)
        if len(live):
            self._solve(live, q[live], d[live])
        v = world.v_max * torch.sigmoid(self.z_v[:, 0])
        v = torch.where(d.sum(-1) >= world.done_threshold, v, torch.zeros_like(v))
        action = {"speed": v, "heading": self.theta[:, 0].clone()}
        # warm start: shift by one slot, repeat the last action (finished rows are unused)
        self.z_v = torch.cat((self.z_v[:, 1:], self.z_v[:, -1:]), 1)
        self.theta = torch.cat((self.theta[:, 1:], self.theta[:, -1:]), 1)
        self.t += 1
        return action

    def _solve(self, idx, q, d):
        sub = self.scenarios[idx]
        window = Scenarios(sub.users, d, q)                 # start the window at the current state
        noise = self._window_noise(idx)
        z_v = self.z_v[idx].clone().requires_grad_()
        theta = self.theta[idx].clone().requires_grad_()
        opt = torch.optim.Adam([z_v, theta], lr=self.cfg.lr)
        for k in range(self.cfg.inner_steps):
            with torch.enable_grad():
                roll = rollout(window, self.world, self.world.v_max * torch.sigmoid(z_v), theta,
                               noise=noise)
                cost = roll.backlog[:, 1:].sum((1, 2))      # [live] window cost per scenario
                opt.zero_grad()
                cost.sum().backward()                       # sum of independent costs: per-row grads
            if k == 0:
                self.window_first[idx, self.t] = cost.detach().double()
            opt.step()
        with torch.no_grad():  # the cost of the plan actually kept (after the last step)
            roll = rollout(window, self.world, self.world.v_max * torch.sigmoid(z_v), theta, noise=noise)
            self.window_last[idx, self.t] = roll.backlog[:, 1:].sum((1, 2)).double()
        self.z_v[idx] = z_v.detach()
        self.theta[idx] = theta.detach()
        self.solves[idx] += 1


def solve(scenarios: Scenarios, world: WorldConfig, *, seed: int, first: int = 0,
          noise: torch.Tensor | None = None, progress: bool = False, **budget) -> Solution:
    """Run the MPC controller on every scenario (all solved together) and score it."""
    check_budget("mpc", budget, MPCConfig)
    scenarios.check_world(world)
    cfg = replace(MPCConfig(), **budget)
    B = len(scenarios)
    # The window model plans on the mean channel, never on the evaluation draw ``noise``,
    # which only the executed closed loop sees.
    controller = MPCController(scenarios, world.mean_channel(), cfg)
    policy = _with_progress(controller, world.horizon, progress)
    t0 = time.perf_counter()
    with torch.no_grad():
        roll, acts = closed_loop_rollout(policy, scenarios, world, noise=noise)
    exec_seconds = (time.perf_counter() - t0) / B
    metrics = mission_metrics(scenarios, world, roll, train_seconds=0.0, exec_seconds=exec_seconds,
                              updates=controller.solves, noise=noise, first=first)
    used = max(int(controller.solves.max()), 1)
    return Solution(method="mpc", metrics=metrics,
                    trajectories={"positions": roll.positions, "backlog": roll.backlog, **acts},
                    history={"window_first": controller.window_first[:, :used],
                             "window_last": controller.window_last[:, :used]},
                    policy=controller)


def _with_progress(controller, total, enabled):
    if not enabled:
        return controller
    from tqdm.auto import tqdm
    bar = tqdm(total=total, desc="mpc slots", leave=False)

    def policy(obs):
        out = controller(obs)
        bar.update(1)
        return out
    return policy


def _execute(artifacts, scenarios, world, rows, *, budget=None, **_):
    # MPC's execution *is* its online solve: a fresh controller, not a stored plan
    return MPCController(scenarios if rows is None else scenarios[rows], world, replace(MPCConfig(), **(budget or {})))


METHOD = Method(
    name="mpc", label="MPC", config=MPCConfig, solve=solve, execute=_execute, role="comparator",
    trained=False, color="tab:brown", marker="P", fast=True,
    budgets={"smoke": {"inner_steps": 2}, "quick": {"inner_steps": 3}}, paper_times=(64.0, None))
