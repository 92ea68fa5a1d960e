"""L4V's training loss: one closed-loop training rollout through the world model, its loss
terms collected per slot and evaluated once on the stacked slots (``l4v`` docstring: the
terms; ``l4v.solve`` differentiates it)."""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch

from paper_artifact.world.energy import energy_per_slot
from paper_artifact.methods.nets import Tape
from paper_artifact.world.model import Scenarios, WorldConfig, observe, step

if TYPE_CHECKING:
    from paper_artifact.methods.l4v import L4VConfig, L4VPolicy

__all__ = ["training_loss", "ROW_WEIGHTS", "MIN_DROP"]


def training_loss(policy: L4VPolicy, forward, scenarios: Scenarios, world: WorldConfig,
                  cfg: L4VConfig, xi: torch.Tensor | None = None, compact: bool = True,
                  weights: dict | None = None):
    """One closed-loop training rollout; returns the per-scenario loss ``[B]`` and the
    number of executed slots ``T'`` (the rollout of a scenario ends at its completion).

    With a ``Tape``'s ``forward`` the rollout drops its finished scenarios whenever half
    of the rows still in it (and at least ``MIN_DROP``) have finished: the batch otherwise
    runs until its slowest scenario completes, and one scenario that never does keeps all
    ``B`` networks running to the horizon.  A finished scenario's later slots have zero
    weight in every loss term (``m = 0`` below), so dropping them changes neither the loss
    nor the gradient, up to float rounding (autograd sums a state's gradient contributions
    in another order once the state has been re-indexed).  ``compact=False`` never drops a
    row: blocks of trials trained together (``l4v.solve_blocks``) then round exactly as
    each block alone, since a block of at most ``MIN_DROP`` rows is never compacted.

    ``weights``: per-row values ``[B]`` of loss weights (``ROW_WEIGHTS``) in place of
    ``cfg``'s, for arms trained together.  A term whose weight is 0 in some rows is then
    evaluated for them and multiplied by 0, which adds exactly nothing (the term is finite)
    to the loss and exact zeros to the gradient, as leaving it out does."""
    weights = weights or {}
    gamma, beta = (weights.get(k, getattr(cfg, k)) for k in ROW_WEIGHTS)
    energy, smooth = (bool((w != 0).any()) if torch.is_tensor(w) else bool(w) for w in (gamma, beta))
    users = scenarios.users
    q, d = scenarios.start, scenarios.demand
    rel = users - q.unsqueeze(-2)
    B = len(scenarios)
    tape = getattr(forward, "__self__", None)
    compact = compact and isinstance(tape, Tape)
    rows = torch.arange(B)  # the scenarios still in the rollout
    alive = torch.ones(B, dtype=torch.bool)
    segments, seg, prev = [], _Segment(), None
    slots = cfg.train_slots or world.horizon
    for t in range(slots):
        a = policy.act(observe(q, rel, d), forward)
        q, d, _, rel = step(q, d, users, a["speed"], a["heading"], world, a.get("alloc"),
                            None if xi is None else xi[:, t])
        seg.add(alive, q, d, a)
        alive = alive & (d.detach().sum(-1) >= world.done_threshold)
        n = int(alive.sum())
        if n == 0:
            break
        # (never after the last slot: nothing would run on the kept rows, and the segment
        # after the drop would be empty)
        if compact and t + 1 < slots and 2 * n <= len(alive) and len(alive) - n >= MIN_DROP:
            segments.append((rows, seg.terms(prev, cfg, world, energy, smooth)))
            keep = alive.nonzero().squeeze(1)
            rows, prev, seg = rows[keep], seg.heading[-1][keep], _Segment()
            q, d, rel, users, alive = q[keep], d[keep], rel[keep], users[keep], alive[keep]
            xi = None if xi is None else xi[keep]
            tape.restrict(rows)
    segments.append((rows, seg.terms(prev, cfg, world, energy, smooth)))

    def total(key):  # a term summed over the segments, per scenario
        acc = torch.zeros(B, dtype=torch.float64)
        for r, terms in segments:
            acc = acc.index_add(0, r, terms[key])
        return acc.to(q.dtype)

    executed = total("executed")
    scale = 1.0 / scenarios.demand.sum(-1) if cfg.normalize_by_demand else 1.0
    loss = scale * total("stage")
    if cfg.preact_l2:
        loss = loss + cfg.preact_l2 * total("preact")
    if energy:
        loss = loss + gamma * total("energy")
    if smooth:
        loss = loss + beta * total("smooth") / (executed - 1).clamp(min=1)
    return loss, executed


# the loss weights that may differ between the rows of one batch (``weights``)
ROW_WEIGHTS = ("energy_gamma", "smooth_beta")


# Dropping a few rows saves next to nothing (a slot's cost is mostly per-op overhead
# until the batch is large), costs a copy of the kept networks, and perturbs the float
# rounding; small batches are therefore never compacted and stay bit-identical to their
# scenarios run alone.
MIN_DROP = 8


class _Segment:
    """The slots of a rollout run on one set of rows.  Only the policy and the world step
    must run slot by slot; every loss term is a sum over slots of a function of that
    slot's state and action, so those are collected and the terms evaluated once on the
    stacked slots: per slot a term would cost a dozen tiny autograd nodes, forward and
    backward, for next to no arithmetic."""

    def __init__(self):
        self.alive, self.q, self.d, self.z, self.heading, self.speed = [], [], [], [], [], []

    def add(self, alive, q, d, a):
        self.alive.append(alive), self.q.append(q), self.d.append(d)
        self.z.append(a.get("z")), self.heading.append(a["heading"]), self.speed.append(a["speed"])

    def terms(self, prev_heading, cfg: L4VConfig, world: WorldConfig, energy: bool | None = None,
              smooth: bool | None = None) -> dict:
        """Per-row sums of the loss terms (the energy and smoothness terms where asked; None:
        where ``cfg``'s weight is not 0); ``prev_heading`` is the heading of the slot before
        the segment (None for the rollout's first)."""
        energy = bool(cfg.energy_gamma) if energy is None else energy
        smooth = bool(cfg.smooth_beta) if smooth is None else smooth
        # Sums over slots in float64, exact for float32 terms: a scenario's loss then does
        # not depend on the batch it is in (how many slots the batch ran, where its rollout
        # was split), as with running sums slot by slot, whose trailing terms are exact
        # zeros; a float32 sum over the slots would round differently for each length.
        def total(x):
            return x.sum(1, dtype=torch.float64)

        m = torch.stack(self.alive, 1).to(self.d[0].dtype)  # [rows, slots]: alive before the slot
        cost = torch.stack(self.d, 1).sum(-1)
        if cfg.position_penalty:
            q = torch.stack(self.q, 1)
            cost = cost + cfg.position_penalty * torch.relu(q.abs().sum(-1) - world.area_size)
        out = {"executed": total(m), "stage": total(m * cost)}
        if cfg.preact_l2:
            out["preact"] = total(m * torch.stack(self.z, 1) ** 2)
        if energy:
            out["energy"] = total(m * energy_per_slot(torch.stack(self.speed, 1), world, cfg.c_v))
        if smooth:  # (theta[t] - theta[t-1])^2 for every slot that has a predecessor
            first = [] if prev_heading is None else [prev_heading]
            h = torch.stack(first + self.heading, 1)
            dh = h[:, 1:] - h[:, :-1]        # one per slot with a predecessor: the last ones
            if cfg.heading == "vector":      # the turn itself, wrapped into [-pi, pi): no seam
                dh = torch.remainder(dh + math.pi, 2 * math.pi) - math.pi
            dh2 = dh ** 2
            out["smooth"] = total(m[:, m.shape[1] - dh2.shape[1]:] * dh2)
        return out
