"""L4V: learn a deterministic trajectory policy by backpropagating through the world
model (paper Sec. V).  One independent 64-64-32 policy per scenario, all trained at once.

Per update, every still-training scenario runs one closed-loop rollout from its start;
the loss terms are collected per slot and summed on the stacked rollout, reverse-mode AD through the whole unrolled graph
evaluates the closed-loop adjoint (eqs. closed_loop_adjoint / closed_loop_gradient), the
gradient is norm-clipped per scenario (eq. clip) and one Adam step is taken.  A
scenario's rollout graph ends at its own completion slot (as in the released code), and
a scenario whose loss has stopped changing is frozen for good.

The default loss is the released code's (see ``LOSS_PRESETS``):

    sum_{t=1..T'} [ sum_i d_i[t] + 0.01 * relu(|q_x[t]| - L/2 + |q_y[t]| - L/2) ] / sum_i D_i
      + beta * mean_t (theta[t+1] - theta[t])^2          (eq. smooth, beta = 0.01)
      + 1e-3 * sum_t z_theta[t]^2                        (heading pre-activation L2)
      + gamma * sum_t P(v[t]) tau                        (eq. j_energy, off by default)

The paper's J_total keeps only the backlog, smoothness and energy terms, unnormalised
(``loss="paper"``).  The released position penalty sums the two coordinates before the
ReLU, so it is only active outside the diamond |x| + |y| > L; it is reproduced as is.

Repairs (options, off by default; the paper's L4V, which every claim uses, is the default)
------------------------------------------------------------------------------------------
The comparators have released-faithful options; these are L4V's, for symmetry (the
attribution study, ``paper_artifact.areas.attribution.attribution``):

- ``select="best"``: return the policy of the training rollout with the lowest completion
  time (ties: the lower training loss; the earliest on equal loss) instead of the policy
  after the last update.  In the deterministic channel every training rollout is an
  evaluation rollout of the policy it was run with (same layout, same start, same
  dynamics), so the selection costs no extra rollout: the kept weights are re-executed
  once, like any final policy, and scored by ``mission_metrics`` (float rounding of the
  batched training forward may differ from the evaluation's in the last bits).  Under a
  stochastic channel a training rollout is one training draw of the channel, so the
  lowest completion would select on noise, not on the held-out evaluation draws: refused.
  The row's ``selected_update`` names the update whose rollout was kept.
- ``heading="vector"``: the heading is the angle of a 2-vector, ``atan2(z_s, 1 + z_c)``
  (the offset 1 keeps the initial headings near 0, as the released ``pi tanh`` does), so
  turning through the -x direction costs nothing special; the smoothness term then uses
  the wrapped difference of headings (in ``[-pi, pi)``).  The released heading
  pre-activation L2 is a term of the ``tanh`` parameterisation (it keeps ``pi tanh(z)``
  off its saturation at the seam); the vector has no such pre-activation, so under
  ``"vector"`` that term is absent (``L4VConfig.preact_l2``).
- no early stop: ``conv_tol=0`` (no loss change is ever below 0), i.e. the full
  ``max_updates`` updates.

The fast path (``fast=True``, ``--fast`` of the runners; off by default): the same training
(objective, gradient, clipping, AdamW, stopping rules) and the same executed missions, each
update and each evaluation one call into a compiled kernel that runs every scenario to its
own completion (``l4v_fast``).  It rounds differently from the default path, so its shards are
its own (the option is in their key); every committed shard is the default path's.

Divergence: a scenario whose training loss or gradient is not finite (a NaN or inf from
the rollout or its backward pass) is stopped at that update, which is not applied; its
policy is its last finite one, executed and scored like any other, and its row says
``diverged = True`` and ``diverged_at`` (the update).  Nothing non-finite reaches a
median: tables count the flag (``attribution.arm_table``).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import pandas as pd
import torch

from paper_artifact.methods.nets import BatchedMLP
from paper_artifact.world.solution import Solution, check_budget, mission_metrics
from paper_artifact.world.model import (Scenarios, WorldConfig, closed_loop_rollout, evaluation_draws,
                                        obs_dim, sample_channel_noise, service_rate, step, trial_indices)
from paper_artifact.methods import l4v_fast
from paper_artifact.methods.l4v_loss import MIN_DROP, ROW_WEIGHTS, training_loss   # solve looks training_loss up here (tests replace it)
from paper_artifact.methods.l4v_train import optimizer, train, training_fading
from paper_artifact.methods.rl.checkpoint import fingerprint
from paper_artifact.methods.spec import Method, validate_config

__all__ = ["L4VConfig", "LOSS_PRESETS", "solve", "solve_blocks", "train", "training_loss", "L4VPolicy", "train_one_eager"]


@dataclass(frozen=True)
class L4VConfig:
    """Hyperparameters, in one place; defaults are the paper's / the released code's."""

    lr: float = 1e-3                  # AdamW learning rate
    weight_decay: float = 0.0         # released AdamW has weight_decay=0 (= Adam)
    max_updates: int = 2000           # full-gradient updates per scenario
    grad_clip: float = 1.0            # C of eq. (clip), per scenario
    smooth_beta: float = 0.01         # beta of J_smooth
    energy_gamma: float = 0.0         # gamma of J_energy
    normalize_by_demand: bool = True  # released: divide backlog/position terms by sum_i D_i
    position_penalty: float = 0.01    # released diamond-shaped out-of-area penalty
    heading_preact_l2: float = 1e-3   # released L2 on the heading pre-activation
    conv_tol: float = 1e-3            # released rule: |L_e - L_{e-1}| < tol ...
    conv_patience: int = 5            # ... for this many consecutive updates (conv_tol=0: no
                                      # early stop, the full max_updates)
    learn_allocation: bool = False    # softmax OFDMA allocation head (Sec. VI-F)
    heuristic_allocation: bool = False  # sanity arm: a ∝ R_i(q[t]) 1[d_i > 0], not learned
    train_slots: int | None = None    # rollout length in training (None: world.horizon)
    c_v: float = 1.0                  # speed conversion of the energy model
    heading: str = "tanh"             # released: pi tanh(z); "vector": the angle of a 2-vector
    select: str = "last"              # released: the last policy; "best": the best training rollout's
    fast: bool = False                # the compiled update and executor (``l4v_fast``): same training,
                                      # other rounding; off: the eager path every committed shard used

    def __post_init__(self):
        validate_config(self, positive=("lr", "grad_clip", "max_updates", "conv_patience", "train_slots"),
                        choices={"heading": HEADINGS, "select": SELECTS})
        if self.learn_allocation and self.heuristic_allocation:
            raise ValueError("L4VConfig: learn_allocation and heuristic_allocation are exclusive")

    @property
    def allocates(self) -> bool:
        return self.learn_allocation or self.heuristic_allocation

    @property
    def preact_l2(self) -> float:
        """The heading pre-activation L2 weight in effect: a term of the ``tanh`` heading only."""
        return self.heading_preact_l2 if self.heading == "tanh" else 0.0

    @property
    def head(self) -> int:
        """Outputs of the policy head before the allocation logits: heading (1 or 2), speed."""
        return 2 if self.heading == "tanh" else 3


HEADINGS = ("tanh", "vector")
SELECTS = ("last", "best")


LOSS_PRESETS = {
    "released": {},
    "paper": dict(normalize_by_demand=False, position_penalty=0.0, heading_preact_l2=0.0),
}


class L4VPolicy:
    """The deterministic policy head on a ``BatchedMLP``: heading ``pi tanh(z)``, speed
    ``v_max sigmoid``, optional allocation ``softmax`` over users (``learn_allocation``),
    or the one-line rule ``a_i ∝ R_i 1[d_i > 0]`` (``heuristic``): each unfinished user's
    share in proportion to its equal-split, mean-channel rate at the current position,
    the sanity arm that tells whether *learning* the allocation beats a rule."""

    def __init__(self, mlp: BatchedMLP, world: WorldConfig, learn_allocation: bool,
                 heuristic: bool = False, heading: str = "tanh"):
        self.mlp, self.world, self.learn_allocation = mlp, world, learn_allocation
        self.heuristic, self.heading = heuristic, heading

    def act(self, obs: torch.Tensor, forward=None) -> dict:
        out = (forward or self.mlp)(obs)
        speed = self.world.v_max * torch.sigmoid(out[..., 1])
        if self.heading == "vector":   # outputs (z_c, z_v, z_s): no seam, no pre-activation
            a, head = {"heading": torch.atan2(out[..., 2], 1.0 + out[..., 0]), "speed": speed}, 3
        else:
            z = out[..., 0]
            a, head = {"z": z, "heading": math.pi * torch.tanh(z), "speed": speed}, 2
        if self.learn_allocation:
            a["alloc"] = torch.softmax(out[..., head:], -1)
        elif self.heuristic:
            a["alloc"] = heuristic_allocation(obs, self.world)
        return a

    __call__ = act


def heuristic_allocation(obs: torch.Tensor, world: WorldConfig) -> torch.Tensor:
    """``a_i ∝ R_i(q) 1[d_i > 0]`` from the observation ``[q, w - q, d]`` (the policy does
    not see the fading, so ``R_i`` is the xi = 1 rate); all users finished: equal split."""
    N = world.num_users
    rel, d = obs[..., 2:2 + 2 * N].unflatten(-1, (N, 2)), obs[..., 2 + 2 * N:]
    w = service_rate(None, None, None, None, world, rel=rel) * (d > 0)
    total = w.sum(-1, keepdim=True)
    return torch.where(total > 0, w / total.clamp(min=1e-30), torch.full_like(w, 1.0 / N))


TRAIN_NOISE = ("resample", "fixed")


def check_solve_args(name: str, budget: dict, loss: str, train_noise, eval_rollouts) -> None:
    """The checks of ``solve``'s arguments, shared by the methods built on it (``l4v_fleet``);
    each error names the method and the value."""
    check_budget(name, budget, L4VConfig)
    if loss not in LOSS_PRESETS:
        raise ValueError(f"{name}: unknown loss preset {loss!r}; valid: {', '.join(LOSS_PRESETS)}")
    if train_noise is not None and train_noise not in TRAIN_NOISE:
        raise ValueError(f"{name}: train_noise must be one of {TRAIN_NOISE} or None, got {train_noise!r}")
    if isinstance(eval_rollouts, bool) or not isinstance(eval_rollouts, int) or eval_rollouts < 1:
        raise ValueError(f"{name}: eval_rollouts must be a positive integer, got {eval_rollouts!r}")


def solve(scenarios: Scenarios, world: WorldConfig, *, seed: int, first: int = 0,
          loss: str = "released", noise: torch.Tensor | None = None, train_noise: str | None = None,
          eval_rollouts: int = 1, progress: bool = False, init: dict | None = None, checkpoint=None,
          blocks: list[int] | None = None, row_weights: dict | None = None, **budget) -> Solution:
    """Train one L4V policy per scenario and execute it, frozen.

    ``budget`` overrides ``L4VConfig`` fields (e.g. ``max_updates``).  ``loss`` picks a
    preset of the extra loss terms (``"released"`` or ``"paper"``).
    Scenario ``i``'s result depends only on ``(seed, first + i)`` and its own layout.

    Under a stochastic channel training and evaluation draws are separate:

    * ``train_noise="resample"``: a fresh draw per update from ``(seed, trial,
      "channel_train", update)`` (the paper's pathwise gradient: for each draw the gradient
      of that draw's loss is exact);
    * ``train_noise="fixed"``: training on evaluation draw 0 itself, i.e. clairvoyant; kept
      only as a labelled sensitivity arm;
    * evaluation: ``eval_rollouts`` held-out draws ``(seed, trial, "channel", r)``
      (``world.evaluation_draws``), the same for every arm, or ``noise`` (``[B,T,N,3]`` or
      ``[B,R,T,N,3]``) if given.  The metrics then have one row per (scenario, rollout)
      and the trajectories a rollout axis after the scenario axis when ``R > 1``.

    A deterministic world ignores all three (one rollout, xi = 1).

    ``init``: start from these weights instead of the seeded ones (a ``BatchedMLP`` state
    dict with one row, used for every scenario, or one per scenario): fine-tuning a
    pretrained policy (``l4v_zeroshot``).

    ``checkpoint`` (a ``methods.rl.checkpoint.Checkpoint``): the whole training state is
    saved there now and then, and a restarted run resumes from it with exactly the rows of
    an uninterrupted run (a stochastic-channel shard trains for an hour or more).

    ``blocks`` (row counts summing to ``B``; ``first`` then lists every row's trial index):
    the rows are several blocks of trials (``solve_blocks``), trained as each block alone
    (training rollouts keep every row, ``training_loss(compact=False)``, and gradients are
    contracted block by block, ``train(blocks=...)``) and scored block by block.
    ``row_weights`` (``{name: one value per row}``, names in ``l4v_loss.ROW_WEIGHTS``): loss
    weights that differ between the rows, e.g. the arms of the smoothness sweep.
    """
    check_solve_args("l4v", budget, loss, train_noise, eval_rollouts)
    scenarios.check_world(world)
    cfg = replace(L4VConfig(), **{**LOSS_PRESETS[loss], **budget})
    weights = _row_weights(row_weights, len(scenarios), scenarios.dtype)
    B, N, dtype = len(scenarios), world.num_users, scenarios.dtype
    trials = trial_indices(first, B)
    eval_noise = None
    if cfg.select == "best" and not world.deterministic_channel:
        raise ValueError("l4v: select='best' needs a deterministic channel: under a stochastic one a training "
                         "rollout is one training draw, so its completion time would select on noise, not on "
                         "the held-out evaluation draws; use select='last'")
    if not world.deterministic_channel:
        if train_noise is None:
            raise ValueError("l4v: the world has a stochastic channel: train_noise must be 'resample' "
                             "(a fresh training draw per update) or 'fixed' (train on the evaluation draw)")
        if noise is None:
            eval_noise = evaluation_draws(world, B, eval_rollouts, seed, first=trials, dtype=dtype)
        else:
            eval_noise = noise if noise.dim() == 5 else noise.unsqueeze(1)
    mlp = BatchedMLP(B, obs_dim(N), cfg.head + (N if cfg.learn_allocation else 0), seed=seed, first=first,
                     dtype=dtype)
    if init is not None:
        mlp.load_state_dict({k: v.to(dtype).expand_as(t).clone() for (k, t), v in
                             zip(mlp.state_dict().items(), (init[k] for k in mlp.state_dict()))})
    if cfg.fast:
        l4v_fast.check(cfg, world)
    policy = L4VPolicy(mlp, world, cfg.learn_allocation, cfg.heuristic_allocation, cfg.heading)
    # (W1, b1, W2, b2, ...): the order in which ``grads`` is assembled below
    opt = optimizer(mlp, cfg)
    train_slots = cfg.train_slots or world.horizon
    train_xi = training_fading(world, train_noise, eval_noise, lambda idx, e: sample_channel_noise(
        world, len(idx), train_slots, seed, first=[trials[i] for i in idx.tolist()], dtype=dtype,
        stream="channel_train", draw=e))

    def rollout_loss(idx, forward, e):
        return training_loss(policy, forward, scenarios[idx], world, cfg, train_xi(idx, e), compact=blocks is None,
                             weights={k: w[idx] for k, w in weights.items()})

    trainer = l4v_fast.Trainer(mlp, opt, scenarios, world, cfg, weights) if cfg.fast else None

    def fast_step(idx, e):   # the fast path: the whole update of the rows idx in one call
        return trainer.step(idx, train_xi(idx, e))

    fp = None if checkpoint is None else fingerprint(
        policy, scenarios, world, (cfg, loss, train_noise, init is not None, row_weights,
                                   l4v_fast.SOURCE.read_text() if cfg.fast else None), seed, first,
        modules=("paper_artifact.methods.l4v_loss", "paper_artifact.methods.l4v_train", "paper_artifact.methods.nets",
                 "paper_artifact.world.model", "paper_artifact.world.energy", "paper_artifact.methods.l4v_fast"))
    updates, converged_at, history, train_seconds, marks = train(
        mlp, opt, rollout_loss, cfg, B, progress, checkpoint=checkpoint, fingerprint=fp, select=cfg.select,
        blocks=blocks, step=fast_step if cfg.fast else None)

    R = 1 if eval_noise is None else eval_noise.shape[1]
    spans, lo = [], 0
    for n in blocks or [B]:   # each block executed and scored on its own, exactly as alone
        rows = torch.arange(lo, lo + n)
        spans.append((rows, policy if blocks is None else L4VPolicy(
            mlp.select(rows), world, cfg.learn_allocation, cfg.heuristic_allocation, cfg.heading)))
        lo += n
    tables, trajs = [], []
    for r in range(R):
        parts = []
        for b, (rows, pol) in enumerate(spans):
            sc = scenarios if blocks is None else scenarios[rows]
            eps = None if eval_noise is None else eval_noise[rows, r]
            t1 = time.perf_counter()
            with torch.no_grad():
                roll, acts = (l4v_fast.execute(pol, sc, world, noise=eps) if cfg.fast else
                              closed_loop_rollout(pol, sc, world, noise=eps))
            exec_seconds = (time.perf_counter() - t1) / len(rows)
            m = mission_metrics(sc, world, roll, train_seconds=train_seconds, exec_seconds=exec_seconds,
                                updates=updates[rows], noise=eps, first=first if blocks is None else
                                [trials[i] for i in rows.tolist()], rollout=r,
                                allocation="free" if cfg.allocates else "equal")
            m["converged_at"] = converged_at[rows].numpy()
            m["diverged"] = (marks["diverged_at"][rows] >= 0).numpy()
            m["diverged_at"] = marks["diverged_at"][rows].numpy()
            if cfg.select == "best":
                m["selected_update"] = marks["best_at"][rows].numpy()
            if blocks is not None:
                m["_block"] = b      # blocks may share trial indices (arms): solve_blocks splits by this
            tables.append(m)
            parts.append({"positions": roll.positions, "backlog": roll.backlog, **acts})
        trajs.append({k: torch.cat([p[k] for p in parts]) for k in parts[0]})
    metrics = pd.concat(tables).sort_values(["scenario", "rollout"], kind="stable").reset_index(drop=True)
    trajectories = trajs[0] if R == 1 else {k: torch.stack([t[k] for t in trajs], 1) for k in trajs[0]}
    return Solution(
        method="l4v", metrics=metrics, trajectories=trajectories,
        history=history, policy=policy)


def _row_weights(row_weights, B: int, dtype) -> dict:
    """``solve``'s ``row_weights`` as tensors ``[B]``, each value checked as its config field."""
    out = {}
    for k, values in (row_weights or {}).items():
        if k not in ROW_WEIGHTS:
            raise ValueError(f"l4v: row_weights may hold {', '.join(ROW_WEIGHTS)}, got {k!r}")
        if len(values) != B:
            raise ValueError(f"l4v: row_weights[{k!r}] has {len(values)} values for {B} scenarios")
        for v in values:
            L4VConfig(**{k: v})
        out[k] = torch.tensor([float(v) for v in values], dtype=dtype)
    return out


def solve_blocks(blocks, *, firsts, seed: int, row_options: dict | None = None, **kwargs) -> list[Solution]:
    """Several blocks of trials of one setting (``[(scenarios, world)]``, block ``k``'s
    trials numbered from ``firsts[k]``), trained as one batch; returns one ``Solution`` per
    block, bit-identical to ``solve`` of that block alone but for the timing columns.
    ``row_options`` (``{name: one value per block}``, None: the default; names in
    ``l4v_loss.ROW_WEIGHTS``): loss weights that differ between the blocks, e.g. the
    shards of several arms of the smoothness sweep.

    Why: a training slot costs about the same for 1 and for 40 scenarios (per-operation
    overhead, not arithmetic, dominates at these sizes), so four blocks of five trials
    train in about the time of one.  Exact because every row's arithmetic is its own (its
    weights, draws and optimiser state; losses summed in float64), because the batch never
    drops finished rows (a block of at most ``MIN_DROP`` rows alone never does either;
    longer blocks are refused), because each block's weight gradients are contracted over
    the slots its own rollouts ran (the batch runs until its slowest block completes) and
    because each block is scored on its own (``solve(blocks=...)``)."""
    worlds = {w for _, w in blocks}
    if len(worlds) != 1:
        raise ValueError(f"l4v.solve_blocks: the blocks must share one world, got {len(worlds)} different ones")
    if len(firsts) != len(blocks):
        raise ValueError(f"l4v.solve_blocks: {len(firsts)} firsts for {len(blocks)} blocks")
    sizes = [len(sc) for sc, _ in blocks]
    if max(sizes) > MIN_DROP:
        raise ValueError(f"l4v.solve_blocks: blocks of at most {MIN_DROP} trials (alone, a longer one may drop "
                         f"finished rows from its rollouts, which rounds differently), got {sizes}")
    if kwargs.get("noise") is not None:
        raise ValueError("l4v.solve_blocks: explicit noise is not supported; blocks use their held-out draws")
    trials = [i for f, n in zip(firsts, sizes) for i in trial_indices(f, n)]
    merged = Scenarios(*(torch.cat([getattr(sc, k) for sc, _ in blocks]) for k in ("users", "demand", "start")))
    weights = {k: [getattr(L4VConfig(), k) if v is None else v for v, n in zip(values, sizes) for _ in range(n)]
               for k, values in (row_options or {}).items()}
    sol = solve(merged, blocks[0][1], seed=seed, first=trials, blocks=sizes, row_weights=weights, **kwargs)
    out, lo, p = [], 0, sol.policy
    for b, n in enumerate(sizes):
        rows = torch.arange(lo, lo + n)
        metrics = sol.metrics[sol.metrics._block == b].drop(columns="_block").reset_index(drop=True)
        used = int(metrics.updates.max())    # the block's own history length, as alone
        out.append(Solution(method=sol.method, metrics=metrics,
                            trajectories={k: v[rows] for k, v in sol.trajectories.items()},
                            history={k: v[rows, :used] for k, v in sol.history.items()},
                            policy=L4VPolicy(p.mlp.select(rows), p.world, p.learn_allocation, p.heuristic, p.heading)))
        lo += n
    return out


def train_one_eager(users, demand, world: WorldConfig, *, seed: int, index: int = 0,
                    max_updates: int = 2000, loss: str = "released", **budget):
    """The straightforward single-scenario implementation: ``torch.nn`` layers, a plain
    Python loop over slots, ``torch.optim.AdamW`` and ``clip_grad_norm_``.  Kept as the
    reference that the batched solver is tested against and benchmarked against.
    Returns (network, list of per-update losses)."""
    cfg = replace(L4VConfig(), **{**LOSS_PRESETS[loss], "max_updates": max_updates, **budget})
    N = world.num_users
    batched = BatchedMLP(1, obs_dim(N), 2, seed=seed, first=index, dtype=users.dtype)
    layers = []
    for k, (W, b) in enumerate(zip(batched.weights, batched.biases)):
        lin = torch.nn.Linear(W.shape[1], W.shape[2], dtype=users.dtype)
        with torch.no_grad():
            lin.weight.copy_(W[0].T)
            lin.bias.copy_(b[0])
        layers += [lin, torch.nn.ReLU()] if k < len(batched.weights) - 1 else [lin]
    net = torch.nn.Sequential(*layers)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    total_demand = float(demand.sum())
    losses, prev, stable = [], math.inf, 0
    for e in range(cfg.max_updates):
        q = torch.zeros(2, dtype=users.dtype)
        d = demand.clone()
        loss = torch.zeros((), dtype=users.dtype)
        headings, preact = [], torch.zeros((), dtype=users.dtype)
        for t in range(cfg.train_slots or world.horizon):
            out = net(torch.cat((q, (users - q).flatten(), d)))
            theta = math.pi * torch.tanh(out[0])
            v = world.v_max * torch.sigmoid(out[1])
            q, d, _, _ = step(q, d, users, v, theta, world)      # the world model's slot, unbatched
            step_cost = d.sum() + cfg.position_penalty * torch.relu(q.abs().sum() - world.area_size)
            loss = loss + (step_cost / total_demand if cfg.normalize_by_demand else step_cost)
            preact = preact + out[0] ** 2
            headings.append(theta)
            if d.sum() < world.done_threshold:
                break
        if len(headings) > 1:
            h = torch.stack(headings)
            loss = loss + cfg.smooth_beta * ((h[1:] - h[:-1]) ** 2).mean()
        loss = loss + cfg.heading_preact_l2 * preact
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
        opt.step()
        value = loss.item()
        losses.append(value)
        stable = stable + 1 if abs(prev - value) < cfg.conv_tol else 0
        prev = value
        if stable >= cfg.conv_patience:
            break
    return net, losses


def policy_from_state(state: dict, world: WorldConfig, *, learn_allocation: bool = False,
                      dtype=None, heading: str = "tanh") -> L4VPolicy:
    """Rebuild trained policies from ``BatchedMLP.state_dict()`` (as saved with results)."""
    W0, Wl = state["weights.0"], state[f"weights.{len([k for k in state if k.startswith('weights.')]) - 1}"]
    mlp = BatchedMLP(W0.shape[0], W0.shape[1], Wl.shape[2], seed=0, dtype=W0.dtype)
    mlp.load_state_dict(state)
    if dtype is not None:
        mlp = mlp.to(dtype)
    return L4VPolicy(mlp, world, learn_allocation, heading=heading)


def _fast_budget(options: dict, optional: bool = False) -> dict:
    """``{"fast": True}`` for a shard whose options the fast path supports, else ``{}``; with
    ``optional``, ``{}`` also where the kernel cannot be built here (no C++ compiler)."""
    cfg = L4VConfig(**{k: v for k, v in options.items() if k in L4VConfig.__dataclass_fields__})
    if l4v_fast.supported(cfg) or (optional and not l4v_fast.available()):
        return {}
    return {"fast": True}


def _execute(artifacts, scenarios, world, rows, budget=None, **_):
    heading = (budget or {}).get("heading", "tanh")
    net = BatchedMLP.from_state(artifacts["policy_state"], rows)
    return L4VPolicy(net, world, learn_allocation=net.dims[-1] > L4VConfig(heading=heading).head, heading=heading)


METHOD = Method(
    name="l4v", label="L4V", config=L4VConfig, solve=solve, execute=_execute, role="proposed",
    solve_settings=solve_blocks, group_over="trials", group_rows=MIN_DROP, row_options=ROW_WEIGHTS,
    trained=True, color="tab:blue", marker="o", fast=True, released_name="dso",
    columns=("converged_at", "diverged", "diverged_at", "selected_update"),
    budgets={"smoke": {"max_updates": 10, "train_slots": 100}, "quick": {"max_updates": 20}}, paper_times=(293.0, 0.053),
    fast_budget=_fast_budget)
