"""The structured, differentiable wireless world model (paper Sec. III-IV).

Everything here is pure, batched torch: the leading dimension of every tensor is
the scenario, nothing holds hidden state, and every function is differentiable
(almost everywhere) in its tensor inputs.

Slot convention (the released simulator's, used by every method in this
package): the action of slot ``t`` moves the AAV from ``q[t]`` to ``q[t+1]`` and
the slot is then served at the *new* position,

    q[t+1] = q[t] + v[t] [cos theta[t], sin theta[t]]
    d[t+1] = max(0, d[t] - tau * R(q[t+1]))

so ``backlog[:, 0]`` is the initial demand and ``backlog[:, t]`` is what is left
after ``t`` served slots.  A mission succeeds at the first slot ``t >= 1`` whose
total backlog is below ``success_tol * N``; otherwise it is capped at the
horizon and the capped value is kept in every statistic.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

# The scenarios and their random streams live in ``scenarios``, the certified lower bound in
# ``bounds``, the propulsion energy in ``energy``.  The scenario names are re-exported here:
# nearly every caller takes a world and its scenarios together.
from paper_artifact.world.scenarios import (Scenarios, evaluation_draws, sample_channel_noise,
                                            sample_scenarios, trial_generator, trial_indices)

__all__ = [
    "WorldConfig", "RowWorld", "Scenarios", "sample_scenarios", "sample_channel_noise", "evaluation_draws",
    "trial_indices", "trial_generator",
    "fading", "squared_norm", "service_rate", "step", "observe", "obs_dim", "Rollout", "rollout",
    "closed_loop_rollout", "feedback_loop", "freeze_after_completion", "completion_slots",
]


# ---------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------

MAX_USERS = 1000        # see WorldConfig.__post_init__
MAX_HORIZON = 100_000
# The range each real field must lie in: the paper's values (normalised units, Sec. VI-A)
# are well inside it; beyond it a value is a typo, and the arithmetic would leave float
# range (tau=1e300 makes an energy of 1e302) or stop meaning anything (nu=50).
WORLD_RANGE = {"area_size": (1e-3, 1e4), "eta": (1e-6, 1e6), "sigma2": (1e-9, 1e6), "tau": (1e-6, 1e3),
               "v_max": (1e-6, 1e3), "delta": (1e-9, 1e6), "nu": (1.0, 8.0), "kappa": (0.0, 10.0)}


@dataclass(frozen=True)
class WorldConfig:
    """The paper's symbols; defaults are its default configuration (Sec. VI-A).

    ``rician_k = inf`` and ``kappa = 0`` give the deterministic channel of the
    broad sweeps (xi = 1); ``nu = 2`` is free-space path loss.
    """

    num_users: int = 4          # K (the released code calls it N)
    area_size: float = 10.0     # L: users live in [-L/2, L/2]^2
    eta: float = 1.0            # unit-distance gain
    sigma2: float = 0.1         # normalised noise power
    tau: float = 0.1            # slot duration
    v_max: float = 0.2          # maximum displacement per slot
    delta: float = 0.1          # clamp on the squared horizontal distance
    nu: float = 2.0             # path-loss exponent
    kappa: float = 0.0          # log-normal shadowing std
    rician_k: float = math.inf  # Rician K-factor
    horizon: int = 500          # slot cap
    success_tol: float = 1e-3   # success when total backlog < success_tol * N

    def __post_init__(self):
        for name in ("area_size", "eta", "sigma2", "tau", "v_max", "delta", "nu",
                     "kappa", "rician_k", "success_tol"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"WorldConfig.{name} must be a number, got {value!r}")
            if math.isnan(value):
                raise ValueError(f"WorldConfig.{name} must not be NaN")
        for name in ("num_users", "horizon"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ValueError(f"WorldConfig.{name} must be an integer, got {value!r}")
        if self.num_users < 1:
            raise ValueError(f"WorldConfig.num_users must be >= 1, got {self.num_users}")
        # Upper bounds that keep one scenario's rollout in memory: a rollout holds the
        # backlog [horizon + 1, N] of every scenario, and MAX_USERS x MAX_HORIZON floats is
        # 0.4 GB; beyond them a typo (10**9 users) would fail later as an allocation error.
        if self.num_users > MAX_USERS:
            raise ValueError(f"WorldConfig.num_users must be <= {MAX_USERS} (a rollout stores "
                             f"[horizon+1, num_users] per scenario), got {self.num_users}")
        if self.horizon > MAX_HORIZON:
            raise ValueError(f"WorldConfig.horizon must be <= {MAX_HORIZON} slots (a rollout stores "
                             f"[horizon+1, num_users] per scenario; the paper's cap is 500), got {self.horizon}")
        if not self.success_tol < 1:   # demand is 2-4 per user: a tolerance of 1 per user is no test
            raise ValueError(f"WorldConfig.success_tol must be < 1 (success: backlog < success_tol * "
                             f"num_users, demand 2-4 per user), got {self.success_tol}")
        for name in ("area_size", "eta", "sigma2", "tau", "v_max", "delta", "nu",
                     "horizon", "success_tol"):
            value = getattr(self, name)
            if not value > 0 or (name != "horizon" and math.isinf(value)):
                raise ValueError(f"WorldConfig.{name} must be positive and finite, got {value}")
        for name in ("kappa", "rician_k"):
            value = getattr(self, name)
            if value < 0:
                raise ValueError(f"WorldConfig.{name} must be >= 0, got {value}")
        if math.isinf(self.kappa):
            raise ValueError(f"WorldConfig.kappa must be finite, got {self.kappa}")
        for name, (lo, hi) in WORLD_RANGE.items():
            value = getattr(self, name)
            if not lo <= value <= hi:
                raise ValueError(f"WorldConfig.{name} must be in [{lo:g}, {hi:g}] (physically meaningful "
                                 f"range; the paper's default is {getattr(WorldConfig, name):g}), got {value:g}")

    def replace(self, **changes) -> "WorldConfig":
        """A copy with some fields changed (validated like the original)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            valid = ", ".join(f.name for f in dataclasses.fields(self))
            raise ValueError(f"unknown WorldConfig field(s) {sorted(unknown)}; valid: {valid}")
        return dataclasses.replace(self, **changes)

    @property
    def deterministic_channel(self) -> bool:
        return self.kappa == 0 and math.isinf(self.rician_k)

    def mean_channel(self) -> "WorldConfig":
        """The same world with xi = 1: what a planner that does not sample the fading plans on."""
        return self.replace(kappa=0.0, rician_k=math.inf)

    @property
    def done_threshold(self) -> float:
        return self.success_tol * self.num_users


class RowWorld:
    """The world of a batch stacked from several settings: ``area_size``, ``eta`` and
    ``sigma2`` are per-row float tensors ``[B, 1]`` (they broadcast against ``[B, N]`` and
    ``[B, 2]``), every other ``WorldConfig`` field is shared and read from the first world.
    ``step`` (and ``service_rate``) accept it in place of a ``WorldConfig`` and round
    exactly as with each row's own scalars, so a row trains as it would in its own world."""

    ROW_FIELDS = ("area_size", "eta", "sigma2")

    def __init__(self, worlds, dtype=torch.float32):
        base = worlds[0]
        for f in dataclasses.fields(WorldConfig):
            if f.name in self.ROW_FIELDS:
                continue
            values = sorted({getattr(w, f.name) for w in worlds}, key=str)
            if len(values) > 1:
                raise ValueError(f"stacked settings must share WorldConfig.{f.name}, got {values}; "
                                 f"only {', '.join(self.ROW_FIELDS)} may differ between rows")
        self.base = base
        for name in self.ROW_FIELDS:
            setattr(self, name, torch.tensor([getattr(w, name) for w in worlds], dtype=dtype).unsqueeze(-1))

    def __getattr__(self, name):        # the shared fields and properties
        if name == "base":
            raise AttributeError(name)
        return getattr(self.base, name)

    def keep(self, rows: torch.Tensor) -> "RowWorld":
        new = object.__new__(RowWorld)
        new.base = self.base
        for name in self.ROW_FIELDS:
            setattr(new, name, getattr(self, name)[rows])
        return new


# ---------------------------------------------------------------------------
# Channel, transition, observation
# ---------------------------------------------------------------------------

def fading(eps: torch.Tensor | None, world: WorldConfig) -> torch.Tensor | None:
    """Eq. (fading): log-normal shadowing times a Rician power gain, reparameterised
    from standard normals ``eps[..., 3]``.  Returns None (xi = 1) for the
    deterministic channel so that callers skip the multiplication entirely.  A stochastic
    channel needs its draw: without one it is an error, not silently xi = 1."""
    if world.deterministic_channel:
        return None
    if eps is None:
        raise ValueError(f"the world has a stochastic channel (kappa={world.kappa}, "
                         f"rician_k={world.rician_k}) but no channel noise was given; pass noise, "
                         "or plan on world.mean_channel()")
    xi = torch.exp(world.kappa * eps[..., 0])
    if not math.isinf(world.rician_k):
        K = world.rician_k
        los = math.sqrt(K / (K + 1.0))
        s = math.sqrt(1.0 / (2.0 * (K + 1.0)))
        xi = xi * ((los + s * eps[..., 1]) ** 2 + (s * eps[..., 2]) ** 2)
    return xi


# From this many elements on, ``squared_norm`` adds the two squares as one elementwise sum
# instead of reducing the last dimension: at GA's sizes ([rows, 32 slots, N, 2]) the reduction
# over a dimension of 2 is several times slower than the sum (``benchmarks/bench_ga.py``); below,
# the reduction is one op fewer, and dispatch is the cost (L4V's, DQN's and DDPG's small batches).
_TWO_TERM_SUM = 4096


def squared_norm(rel: torch.Tensor) -> torch.Tensor:
    """``(rel * rel).sum(-1)`` of 2-vectors ``rel [..., 2]``.  Without autograd, large inputs
    add the two squares instead, with the same bits: each square is one rounding, and the sum of
    two floats is one correctly rounded addition whatever the order or the accumulator
    (``tests/test_world.py``).  With autograd the reduction is always used: the two forms'
    backward passes differ in the sign of a zero gradient."""
    sq = rel * rel
    if rel.numel() < _TWO_TERM_SUM or (rel.requires_grad and torch.is_grad_enabled()):
        return sq.sum(-1)
    return sq[..., 0] + sq[..., 1]


def service_rate(q: torch.Tensor, users: torch.Tensor, alloc: torch.Tensor | None,
                 xi: torch.Tensor | None, world: WorldConfig, *,
                 rel: torch.Tensor | None = None) -> torch.Tensor:
    """Eq. (rate_extended), natural log: ``N a_i ln(1 + eta xi_i / (sigma2 max(|q-w_i|^2, delta)^(nu/2)))``.

    ``q`` is ``[B,2]``, ``users`` ``[B,N,2]``; ``alloc=None`` is the equal split
    (``N a_i = 1``) and ``xi=None`` the deterministic channel.  ``rel = users - q``
    may be passed when the caller already has it.  Returns ``[B,N]``.
    """
    if rel is None:
        rel = users - q.unsqueeze(-2)
    dist2 = squared_norm(rel).clamp(min=world.delta)
    path = dist2 if world.nu == 2.0 else dist2 ** (world.nu / 2.0)
    # ``eta / (sigma2 path)`` written as torch evaluates it for a Python-number eta
    # (``Tensor.__rdiv__``: reciprocal, then multiply), so that eta and sigma2 may also be
    # per-scenario tensors ``[B,1]`` (``RowWorld``) with bit-identical rounding.
    snr = (world.sigma2 * path).reciprocal() * world.eta
    if xi is not None:
        snr = snr * xi
    rate = torch.log1p(snr)
    if alloc is not None:
        rate = world.num_users * alloc * rate
    return rate


def step(q: torch.Tensor, d: torch.Tensor, users: torch.Tensor, speed: torch.Tensor,
         heading: torch.Tensor, world: WorldConfig, alloc: torch.Tensor | None = None,
         xi: torch.Tensor | None = None):
    """One slot of the world model: ``(q[t], d[t], u[t]) -> (q[t+1], d[t+1], R(q[t+1]), rel)``.

    ``rel = users - q[t+1]`` is returned because the next observation needs it.
    """
    q_next = q + speed.unsqueeze(-1) * torch.stack((torch.cos(heading), torch.sin(heading)), -1)
    rel = users - q_next.unsqueeze(-2)
    rate = service_rate(q_next, users, alloc, xi, world, rel=rel)
    d_next = torch.clamp(d - world.tau * rate, min=0.0)
    return q_next, d_next, rate, rel


def obs_dim(num_users: int) -> int:
    return 3 * num_users + 2


def observe(q: torch.Tensor, rel: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
    """The released state encoding, shared by every learned method: the flat vector
    ``[q_x, q_y, (w_1-q)_x, (w_1-q)_y, ..., d_1..d_N]`` of length ``3N+2``, raw."""
    return torch.cat((q, rel.flatten(-2), d), -1)


class Rollout(NamedTuple):
    positions: torch.Tensor  # [B, T+1, 2]
    backlog: torch.Tensor    # [B, T+1, N]
    rates: torch.Tensor      # [B, T, N]  (rate of slot t, served at q[t+1])


def rollout(scenarios: Scenarios, world: WorldConfig, speed: torch.Tensor, heading: torch.Tensor,
            alloc: torch.Tensor | None = None, noise: torch.Tensor | None = None) -> Rollout:
    """Differentiable open-loop rollout of controls ``speed, heading [B,T]`` (alloc ``[B,T,N]``,
    noise ``[B,T,N,3]`` standard normals).  Controls are used as given (no clamping) so that
    gradients reach them; methods keep them feasible."""
    scenarios.check_world(world)
    T = speed.shape[1]
    xi_all = fading(noise, world)
    q, d = scenarios.start, scenarios.demand
    qs, ds, rs = [q], [d], []
    for t in range(T):
        q, d, r, _ = step(q, d, scenarios.users, speed[:, t], heading[:, t], world,
                          None if alloc is None else alloc[:, t],
                          None if xi_all is None else xi_all[:, t])
        qs.append(q), ds.append(d), rs.append(r)
    return Rollout(torch.stack(qs, 1), torch.stack(ds, 1), torch.stack(rs, 1))


def closed_loop_rollout(policy, scenarios: Scenarios, world: WorldConfig, *,
                        slots: int | None = None, noise: torch.Tensor | None = None,
                        stop_when_done: bool = True, observe_fn=None) -> tuple[Rollout, dict]:
    """Roll a feedback policy ``policy(obs [B,3N+2]) -> dict(speed, heading[, alloc])``.

    ``observe_fn(t, q, rel, d, prev) -> obs`` replaces the true observation ``observe(q,
    rel, d)`` as the policy's input (``prev``: the previous slot's observation, None at
    ``t = 0``), e.g. ``faults.ObservationFaults``; it is given the true state and acts on
    the policy input only: the dynamics, the service and the success test keep the truth.

    After a scenario succeeds it is frozen (it no longer moves or changes), so the
    returned arrays hold the final state from its completion slot onwards.  With
    ``stop_when_done`` the loop ends once every scenario has succeeded, and the
    arrays are padded with the final state up to ``slots``.  Returns the rollout and the
    stacked actions (``speed``, ``heading`` ``[B,T]``, ``alloc`` ``[B,T,N]`` if given).
    """
    scenarios.check_world(world)
    obs_fn = (lambda t, q, rel, d, prev: observe(q, rel, d)) if observe_fn is None else observe_fn
    positions, backlog, rates, acts = feedback_loop(
        policy, scenarios.users, scenarios.start, scenarios.demand, world, step=step, observe=obs_fn,
        slots=slots, noise=noise, stop_when_done=stop_when_done)
    return Rollout(positions, backlog, rates), acts


def feedback_loop(policy, users: torch.Tensor, q0: torch.Tensor, d0: torch.Tensor, world: WorldConfig, *,
                  step, observe, slots: int | None = None, noise: torch.Tensor | None = None,
                  stop_when_done: bool = True):
    """The closed loop itself, for any shape of the AAV state: one AAV (``q [B,2]``, this
    module's ``step``) or a fleet (``q [B,M,2]``, ``fleet.step``).  ``observe(t, q, rel, d,
    prev) -> obs``; ``step(q, d, users, speed, heading, world, alloc, xi) -> (q, d, r, rel)``.

    The "frozen after completion" rule lives here: once a scenario's backlog is below
    ``done_threshold`` its speed is 0, it is no longer served and its state no longer
    changes.  Returns ``(positions, backlog, rates, actions)`` stacked along slot axis 1 and
    padded with the final state up to ``slots`` (``stack_padded``)."""
    T = world.horizon if slots is None else slots
    xi_all = fading(noise, world)
    q, d = q0, d0
    rel = users.reshape(users.shape[0], *([1] * (q.dim() - 2)), *users.shape[1:]) - q.unsqueeze(-2)
    done = torch.zeros(len(q), dtype=torch.bool)

    def rows(mask, like):   # a per-scenario [B] mask, broadcast against ``like``
        return mask.reshape(-1, *([1] * (like.dim() - 1)))

    qs, ds, rs, acts = [q], [d], [], {}
    obs, any_done = None, False
    for t in range(T):
        obs = observe(t, q, rel, d, obs)
        a = policy(obs)
        xi = None if xi_all is None else xi_all[:, t]
        if not any_done:   # nothing to freeze yet: the masks below would be no-ops (x * 1, where(False))
            speed = a["speed"]
            q, d, r, rel = step(q, d, users, speed, a["heading"], world, a.get("alloc"), xi)
        else:
            live = (~done).to(q.dtype)
            speed = a["speed"] * rows(live, a["speed"])  # a finished mission hovers and is no longer served
            q_new, d_new, r, rel_new = step(q, d, users, speed, a["heading"], world, a.get("alloc"), xi)
            q = torch.where(rows(done, q), q, q_new)
            d = torch.where(rows(done, d), d, d_new)
            rel = torch.where(rows(done, rel), rel, rel_new)
            r = r * rows(live, r)
        record_actions(acts, speed, a)
        qs.append(q), ds.append(d), rs.append(r)
        done = done | (d.sum(-1) < world.done_threshold)
        any_done = bool(done.any())
        if stop_when_done and any_done and bool(done.all()):
            break
    return stack_padded(qs, ds, rs, acts, T)


def record_actions(acts: dict, speed: torch.Tensor, a: dict) -> None:
    """Append a slot's executed controls (the masked ``speed``, the policy's others) to ``acts``."""
    for k, v in (("speed", speed), *((k, v) for k, v in a.items() if k != "speed")):
        acts.setdefault(k, []).append(v)


def stack_padded(qs: list, ds: list, rs: list, acts: dict, T: int):
    """A closed loop's per-slot lists padded with the final state up to ``T`` slots (speed 0,
    the other controls held, no service) and stacked along a new slot axis 1."""
    pad = T + 1 - len(qs)
    if pad:
        qs += [qs[-1]] * pad
        ds += [ds[-1]] * pad
        rs += [torch.zeros_like(rs[-1])] * pad
        for k in acts:
            fill = torch.zeros_like(acts[k][-1]) if k == "speed" else acts[k][-1]
            acts[k] += [fill] * pad
    return (torch.stack(qs, 1), torch.stack(ds, 1), torch.stack(rs, 1),
            {k: torch.stack(v, 1) for k, v in acts.items()})


# ---------------------------------------------------------------------------
# Mission metrics
# ---------------------------------------------------------------------------

def completion_slots(backlog: torch.Tensor, world: WorldConfig) -> torch.Tensor:
    """First slot ``t >= 1`` whose total backlog is below ``success_tol * N``, else the
    horizon.  ``backlog`` is ``[B, T+1, N]``; returns an int64 ``[B]``."""
    done = backlog[:, 1:].sum(-1) < world.done_threshold
    first = torch.argmax(done.to(torch.int8), dim=1) + 1
    first = torch.where(done.any(1), first, torch.full_like(first, world.horizon))
    return first.clamp(max=world.horizon)


def freeze_after_completion(roll: Rollout, speed: torch.Tensor, world: WorldConfig) -> tuple[Rollout, torch.Tensor]:
    """An open-loop rollout (``rollout``) as ``closed_loop_rollout`` would have executed
    it: from its completion slot on, a mission that succeeded holds its final position and
    backlog, is no longer served (rate 0) and no longer moves (``speed [B,T]`` 0).  Returns
    the frozen rollout and speed (what a planner's executed trajectory is)."""
    T = completion_slots(roll.backlog, world)
    success = roll.backlog[:, 1:].sum(-1).lt(world.done_threshold).any(1)
    t = torch.arange(roll.positions.shape[1])
    after = (t[None, :] > T[:, None]) & success[:, None]                   # [B, T+1]
    idx = torch.where(after, T[:, None], t[None, :])
    positions = torch.gather(roll.positions, 1, idx[..., None].expand(-1, -1, 2))
    backlog = torch.gather(roll.backlog, 1, idx[..., None].expand(-1, -1, roll.backlog.shape[-1]))
    rates = torch.where(after[:, 1:, None], torch.zeros_like(roll.rates), roll.rates)
    speed = torch.where(after[:, 1:], torch.zeros_like(speed), speed)
    return Rollout(positions, backlog, rates), speed
