"""The update loop of per-scenario L4V (``l4v.solve``, ``l4v_fleet.solve``): one place for
the released training rule (Tape gradients, per-scenario clipping, masked AdamW, the
convergence rule), whatever rollout loss it is given."""
from __future__ import annotations

import math
import time

import torch

from paper_artifact.methods.nets import BatchedMLP, MaskedAdam, Tape, clip_grad_norm_per_scenario
from paper_artifact.world.model import fading

__all__ = ["train", "optimizer", "training_fading"]


def optimizer(mlp: BatchedMLP, cfg) -> MaskedAdam:
    """The released AdamW over ``(W1, b1, W2, b2, ...)``: the order ``train`` assembles the gradients in."""
    return MaskedAdam([p for pair in zip(mlp.weights, mlp.biases) for p in pair], lr=cfg.lr,
                      weight_decay=cfg.weight_decay)


def training_fading(world, train_noise, eval_noise, draw):
    """``xi(idx, update)``, the fading of the training rollouts of rows ``idx``: None on the
    deterministic channel (``eval_noise is None``); evaluation draw 0 itself with
    ``train_noise="fixed"`` (clairvoyant, a labelled sensitivity arm); otherwise the fresh
    training draw ``draw(idx, update)`` (standard normals)."""
    fixed = fading(eval_noise[:, 0], world) if train_noise == "fixed" and eval_noise is not None else None

    def xi(idx, e):
        if eval_noise is None:
            return None
        if train_noise == "fixed":
            return fixed[idx]
        return fading(draw(idx, e), world)
    return xi


def train(mlp: BatchedMLP, opt: MaskedAdam, rollout_loss, cfg, B: int, progress: bool = False, *,
          checkpoint=None, fingerprint: str | None = None, select: str = "last", blocks=None, step=None):
    """The update loop shared by every per-scenario L4V (``solve``, ``l4v_fleet``): per update,
    every still-training scenario's rollout loss (``rollout_loss(idx, forward, update) ->
    (loss [len(idx)], executed slots)``, on its own rows of the weights through a ``Tape``),
    per-scenario clipping and one masked Adam step; a scenario whose loss has stopped changing
    (``conv_tol`` for ``conv_patience`` updates) is frozen for good.  A scenario whose loss or
    gradient is not finite is stopped before its step, with its last finite weights
    (``diverged_at``: that update; -1 if none).  ``select="best"``: afterwards every scenario
    holds the weights of its training rollout with the fewest executed slots (then the lowest
    loss), ``best_at`` the update of that rollout (the caller decides when that selection is
    honest: a deterministic channel only).  Returns ``(updates, converged_at, history,
    training seconds per scenario, {"diverged_at", "best_at"})``.

    ``checkpoint`` (a ``methods.rl.checkpoint.Checkpoint``; ``fingerprint``: what the run is a
    function of): the whole training state is saved there now and then, and a restarted run
    resumes from it with exactly the results of an uninterrupted one.

    ``step`` (``(idx, update) -> (loss [len(idx)] float64, executed slots, finite)``, e.g.
    ``l4v_fast.Trainer.step``): the rollouts, their gradients, the clipping and the Adam step
    of every row whose loss and gradient are finite, in place, in one call, in place of
    ``rollout_loss``, a ``Tape``, ``clip_grad_norm_per_scenario`` and ``opt.step``.

    ``blocks`` (row counts summing to ``B``; ``rollout_loss`` must then keep every row):
    the rows are several blocks of trials trained together (``l4v.solve_blocks``); each
    block's weight gradients are contracted over the slots its rollouts alone would have
    run (``Tape.grads(spans)``), so every block trains exactly as alone."""
    active = torch.ones(B, dtype=torch.bool)
    block_of = None if blocks is None else torch.repeat_interleave(torch.arange(len(blocks)), torch.tensor(blocks))
    prev = torch.full((B,), math.inf, dtype=torch.float64)
    stable = torch.zeros(B, dtype=torch.int64)
    updates = torch.zeros(B, dtype=torch.int64)
    converged_at = torch.full((B,), -1, dtype=torch.int64)
    hist_loss = torch.full((B, cfg.max_updates), math.nan, dtype=torch.float64)
    hist_slots = torch.full((B, cfg.max_updates), math.nan, dtype=torch.float64)
    diverged_at = torch.full((B,), -1, dtype=torch.int64)
    best_at = torch.full((B,), -1, dtype=torch.int64)
    if select == "best":   # the weights of each scenario's best training rollout so far
        best = [p.detach().clone() for p in opt.params]
        best_key = torch.full((B, 2), math.inf, dtype=torch.float64)    # (slots, loss), lexicographic
    else:
        best, best_key = [], torch.zeros(0)

    # everything an update changes, in a fixed order (saved and restored in place: the
    # optimiser's parameters are the network's own tensors)
    state = [*opt.params, *opt.m, *opt.v, opt.steps, active, prev, stable, updates, converged_at,
             hist_loss, hist_slots, diverged_at, best_at, *best, best_key]
    start, elapsed = 0, 0.0
    if checkpoint is not None:
        saved = checkpoint.load(fingerprint)
        if saved is not None:
            start, elapsed = saved["next_update"], saved["elapsed"]
            with torch.no_grad():
                for dst, src in zip(state, saved["state"], strict=True):
                    dst.copy_(src)
    bar = _progress(cfg.max_updates, progress)
    bar.update(start)
    t0 = time.perf_counter() - elapsed
    for e in range(start, cfg.max_updates):
        if checkpoint is not None and checkpoint.due():
            checkpoint.save({"fingerprint": fingerprint, "next_update": e, "elapsed": time.perf_counter() - t0,
                             "state": [t.detach().clone() for t in state]})
        idx = active.nonzero().squeeze(1)
        # Only still-training scenarios are rolled out, on their own rows of the weights.
        if step is not None:    # rollout, gradient, clipping and the Adam step of every finite row, in one call
            ran = [p.detach()[idx] for p in opt.params] if select == "best" else []    # before the step
            L, executed, finite = step(idx, e)
            grads = None
        else:
            Ws = [W.detach()[idx].requires_grad_() for W in mlp.weights]
            bs = [b.detach()[idx].requires_grad_() for b in mlp.biases]
            tape = Tape(Ws, bs)
            loss_i, executed = rollout_loss(idx, tape.forward, e)
            loss_i.sum().backward()
            dWs, dbs = tape.grads(None if blocks is None else _spans(block_of[idx], executed))
            grads = [g for pair in zip(dWs, dbs) for g in pair]
            clip_grad_norm_per_scenario(grads, cfg.grad_clip)
            L = loss_i.detach().double()
            finite = torch.isfinite(L) & torch.stack([g.reshape(len(idx), -1).isfinite().all(1) for g in grads]).all(0)
            ran = [t for pair in zip(Ws, bs) for t in pair]
        if select == "best":
            _keep_best(best, best_key, best_at, ran, idx, L, executed, finite, e)
        if not bool(finite.all()):    # diverged: stop the scenario, keep its last finite weights (not stepped)
            diverged_at[idx[~finite]] = e
            active[idx[~finite]] = False
            idx, L, executed = idx[finite], L[finite], executed[finite]
            grads = None if grads is None else [g[finite] for g in grads]
        if grads is not None:         # the fast path's step has updated its finite rows already
            opt.step(grads, idx)
        updates[idx] += 1

        hist_loss[idx, e] = L
        hist_slots[idx, e] = executed.double()
        close = (prev[idx] - L).abs() < cfg.conv_tol
        stable[idx] = torch.where(close, stable[idx] + 1, torch.zeros_like(stable[idx]))
        prev[idx] = L
        newly = idx[stable[idx] >= cfg.conv_patience]
        converged_at[newly] = e - (cfg.conv_patience - 1)
        active[newly] = False
        bar.update(1)
        bar.set_postfix(active=int(active.sum()), slots=int(executed.max()) if len(executed) else 0)
        if not bool(active.any()):
            break
    bar.close()
    seconds = (time.perf_counter() - t0) / B
    if select == "best":
        with torch.no_grad():
            for p, keep in zip(opt.params, best):
                p.copy_(keep)
    used = int(updates.max())
    return (updates, converged_at, {"loss": hist_loss[:, :used], "train_slots": hist_slots[:, :used]},
            seconds, {"diverged_at": diverged_at, "best_at": best_at})


def _keep_best(best, best_key, best_at, ran, idx, L, executed, finite, e):
    """Keep the weights ``ran`` (the rows ``idx`` of every parameter, as this update's rollouts
    ran them) of the rows whose rollout is the best so far: fewest executed slots, then the
    lowest loss (``train``'s ``select="best"``)."""
    slots = executed.detach().double()
    improved = finite & ((slots < best_key[idx, 0]) | ((slots == best_key[idx, 0]) & (L < best_key[idx, 1])))
    rows = idx[improved]
    for keep, p in zip(best, ran):
        keep[rows] = p.detach()[improved]
    best_key[rows] = torch.stack((slots, L), 1)[improved]
    best_at[rows] = e


def _spans(block_of, executed):
    """``[(rows, slots)]`` per block among the rolled-out rows: a block alone runs its
    rollout until its last row completes, i.e. for the most executed slots among its rows."""
    out = []
    for b in block_of.unique():
        rows = (block_of == b).nonzero().squeeze(1)
        out.append((rows, int(executed[rows].max())))
    return out


def _progress(total, enabled):
    from tqdm.auto import tqdm
    return tqdm(total=total, desc="l4v updates", disable=not enabled, leave=False)

