"""Batched per-scenario networks and their optimisers.

Every scenario of a batch owns an independent network: the weights of layer ``k`` are
one tensor ``[B, in, out]`` applied with ``baddbmm``, so one forward pass evaluates all
``B`` networks at once.  Because the batch loss is a sum of per-scenario losses, the
gradient slice ``W.grad[i]`` is exactly scenario ``i``'s own gradient; everything that
acts on gradients (clipping, Adam, stopping) therefore works per scenario, never pooled.
"""
from __future__ import annotations

import math

import torch

from paper_artifact.world.model import trial_generator, trial_indices

__all__ = ["BatchedMLP", "MaskedAdam", "RowAdam", "keep_rows", "store_rows", "Tape",
           "clip_grad_norm_per_scenario", "HIDDEN"]

HIDDEN = (64, 64, 32)  # the 64-64-32 trunk shared by every learned method in the paper


class BatchedMLP(torch.nn.Module):
    """``B`` independent MLPs ``in -> 64 -> 64 -> 32 -> out`` (ReLU trunk, linear head).

    Initialisation follows the released L4V code: Xavier-uniform trunk weights,
    PyTorch-default biases ``U(+-1/sqrt(fan_in))``; head weights ``U(+-head_scale)``
    and default head biases.  ``trunk_bias="zero"`` and ``head_bias="zero"`` give the
    released A2C/DDPG variant; ``init="torch"`` gives PyTorch's ``nn.Linear`` default
    everywhere (the released DQN).  Scenario ``i``'s initial weights depend only on
    ``(seed, first + i)`` (``first`` may also list every scenario's trial index).
    """

    def __init__(self, batch: int, in_dim: int, out_dim: int, *, seed: int, first: int = 0,
                 hidden=HIDDEN, init: str = "xavier", head_scale: float | None = 0.01,
                 trunk_bias: str = "default", head_bias: str = "default",
                 dtype=torch.float32, stream: str = "policy"):
        super().__init__()
        if init not in ("xavier", "torch"):
            raise ValueError(f"BatchedMLP init must be 'xavier' or 'torch', got {init!r}")
        dims = (in_dim, *hidden, out_dim)
        self.batch, self.dims = batch, dims
        Ws = [torch.empty(batch, a, b, dtype=dtype) for a, b in zip(dims[:-1], dims[1:])]
        bs = [torch.empty(batch, b, dtype=dtype) for b in dims[1:]]
        last = len(Ws) - 1
        for i, index in enumerate(trial_indices(first, batch)):
            g = trial_generator(seed, index, stream)
            for k, (W, b) in enumerate(zip(Ws, bs)):
                fan_in, fan_out = W.shape[1:]
                if init == "torch":  # nn.Linear default: kaiming_uniform(a=sqrt 5) == U(+-1/sqrt(fan_in))
                    wb = 1.0 / math.sqrt(fan_in)
                elif k == last and head_scale is not None:
                    wb = head_scale
                else:
                    wb = math.sqrt(6.0 / (fan_in + fan_out))
                W[i].uniform_(-wb, wb, generator=g)
                zero = (head_bias if k == last else trunk_bias) == "zero" and init != "torch"
                if zero:
                    b[i].zero_()
                else:
                    bb = 1.0 / math.sqrt(fan_in)
                    b[i].uniform_(-bb, bb, generator=g)
        self.weights = torch.nn.ParameterList(Ws)
        self.biases = torch.nn.ParameterList(bs)

    def forward(self, x: torch.Tensor, features: bool = False) -> torch.Tensor:
        """``x`` is ``[B, in]`` (one input per network) or ``[B, M, in]`` (M inputs each)."""
        squeeze = x.dim() == 2
        h = x.unsqueeze(1) if squeeze else x
        # Iterating a ParameterList goes through Module.__getattr__ once per item, which
        # for a batch-1 mission slot costs about as much as the arithmetic; the
        # registered parameters are read directly (same tensors, same order).
        Ws = tuple(self.weights._parameters.values())
        bs = tuple(self.biases._parameters.values())
        last = len(Ws) - 1
        for k in range(last + 1):
            h = torch.baddbmm(bs[k].unsqueeze(1), h, Ws[k])
            if k < last:
                h = torch.relu(h)
        return h.squeeze(1) if squeeze else h

    @classmethod
    def from_state(cls, state: dict, rows=None) -> "BatchedMLP":
        """The networks ``rows`` (None: all) of a saved ``state_dict``, layer sizes read from
        the state itself, so any architecture a shard saved fits (``compute``'s executors)."""
        state = {k: v if rows is None else v[rows] for k, v in state.items()}
        Ws = [state[f"weights.{k}"] for k in range(sum(k.startswith("weights.") for k in state))]
        mlp = cls(Ws[0].shape[0], Ws[0].shape[1], Ws[-1].shape[2], seed=0,
                  hidden=tuple(W.shape[2] for W in Ws[:-1]), dtype=Ws[0].dtype)
        mlp.load_state_dict(state)      # the random initialisation is overwritten entirely
        return mlp

    def select(self, idx: torch.Tensor) -> "BatchedMLP":
        """A detached copy holding the networks ``idx`` (for evaluation of a subset)."""
        new = object.__new__(BatchedMLP)
        torch.nn.Module.__init__(new)
        new.batch, new.dims = len(idx), self.dims
        new.weights = torch.nn.ParameterList([W.detach()[idx].clone() for W in self.weights])
        new.biases = torch.nn.ParameterList([b.detach()[idx].clone() for b in self.biases])
        return new


def clip_grad_norm_per_scenario(grads, max_norm: float) -> torch.Tensor:
    """``torch.nn.utils.clip_grad_norm_`` applied to each scenario's slice on its own.

    ``grads`` are tensors with the scenario as leading dimension, scaled in place.
    Returns the per-scenario pre-clipping global L2 norms ``[B]``."""
    norm = sum(g.reshape(g.shape[0], -1).pow(2).sum(1) for g in grads).sqrt()
    coef = (max_norm / (norm + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(coef.view(-1, *([1] * (g.dim() - 1))))
    return norm


class MaskedAdam:
    """Adam(W) that updates only the scenarios it is told to.

    ``torch.optim.Adam`` moves a parameter even when its gradient is zero (the moment
    estimates keep pushing), so a stopped scenario must be excluded from the update
    itself, not only from the loss.  ``step(grads, idx)`` updates rows ``idx`` of every
    parameter with the gradients ``grads`` (one ``[len(idx), ...]`` tensor per
    parameter); their moments and step counts advance, all other rows stay untouched.
    Restricted to those rows this is exactly ``torch.optim.AdamW`` (decoupled weight
    decay; ``weight_decay=0`` is plain Adam, as in the released code).
    """

    def __init__(self, params, lr: float = 1e-3, betas=(0.9, 0.999), eps: float = 1e-8,
                 weight_decay: float = 0.0):
        self.params = list(params)
        self.lr, self.betas, self.eps, self.weight_decay = lr, betas, eps, weight_decay
        B = self.params[0].shape[0]
        self.steps = torch.zeros(B, dtype=torch.int64)
        self.m = [torch.zeros_like(p) for p in self.params]
        self.v = [torch.zeros_like(p) for p in self.params]

    @torch.no_grad()
    def step(self, grads, idx: torch.Tensor | None = None):
        if idx is None:
            idx = torch.arange(self.steps.shape[0])
        if len(idx) == 0:
            return
        b1, b2 = self.betas
        self.steps[idx] += 1
        t = self.steps[idx].double()
        for p, m, v, g in zip(self.params, self.m, self.v, grads):
            shape = (-1,) + (1,) * (p.dim() - 1)
            bc1 = (1 - b1 ** t).to(p.dtype).view(shape)
            bc2_sqrt = (1 - b2 ** t).sqrt().to(p.dtype).view(shape)
            mi = m[idx].mul_(b1).add_(g, alpha=1 - b1)
            vi = v[idx].mul_(b2).addcmul_(g, g, value=1 - b2)
            m[idx], v[idx] = mi, vi
            pi = p[idx]
            if self.weight_decay:
                pi = pi * (1 - self.lr * self.weight_decay)
            p[idx] = pi - (self.lr / bc1) * mi / (vi.sqrt() / bc2_sqrt + self.eps)


# ---------------------------------------------------------------------------
# The working set of a batch of agents (the reinforcement-learning baselines): agents that
# stop are removed from every per-agent tensor, the others step in lockstep.
# ---------------------------------------------------------------------------

class RowAdam:
    """Adam for the working set of a ``BatchedMLP`` (``torch.optim.Adam``'s update rule, no
    weight decay) on one flat ``[B, P]`` buffer of which the network's parameters are views.

    Why not ``torch.optim.Adam``: its ``foreach`` path runs ~10 kernels per parameter
    tensor, about 1 ms per DQN update here, and its ``fused`` kernel rounds a tensor's
    vector body and tail differently (a scenario's result would depend on its position in
    the batch).  On one buffer a step is seven elementwise kernels.  Every agent of the
    working set steps at every call (lockstep), so the step count is shared.
    Usage: ``g = opt.flat(grads)`` (per-parameter gradients, scenario-leading), clip ``g``
    per scenario, ``opt.step(g)``; ``keep(rows)`` shrinks the working set.
    """

    def __init__(self, net, lr: float, betas=(0.9, 0.999), eps: float = 1e-8):
        self.net, self.lr, self.betas, self.eps = net, lr, betas, eps
        self.buf = self._adopt(self.flat(list(net.parameters())).detach().clone())
        self.m = torch.zeros_like(self.buf)
        self.v = torch.zeros_like(self.buf)
        self.steps = 0
        # torch's vectorised sqrt takes a slow path on zeros and subnormals (about 16x
        # slower per element here), and half of v is zero: parameters no minibatch has
        # touched yet, e.g. the heads of DQN's unchosen headings.  Raising v to the
        # smallest normal number first leaves every denominator bit-identical whenever
        # sqrt(tiny) / sqrt(1 - b2) (the largest that term can then be, at step 1) is
        # below a quarter ulp of eps: sqrt(v)/c + eps rounds to eps either way.  For
        # float32 and eps = 1e-8: 3.4e-18 against 2.2e-16.
        tiny = torch.finfo(self.buf.dtype).tiny
        exact = math.sqrt(tiny) / math.sqrt(1 - betas[1]) < eps * 2.0 ** -26
        self._v_floor = tiny if exact else 0.0

    @staticmethod
    def flat(tensors) -> torch.Tensor:
        return torch.cat([t.reshape(t.shape[0], -1) for t in tensors], 1)

    def _adopt(self, buf: torch.Tensor) -> torch.Tensor:
        # parameters() lists the weights, then the biases: the order of ``flat``
        off = 0
        for plist in (self.net.weights, self.net.biases):
            for k, p in enumerate(plist):
                n = p[0].numel()
                plist[k] = torch.nn.Parameter(buf[:, off:off + n].view(buf.shape[0], *p.shape[1:]))
                off += n
        self.net.batch = buf.shape[0]
        return buf

    @torch.no_grad()
    def step(self, g: torch.Tensor) -> None:
        b1, b2 = self.betas
        self.steps += 1
        self.m.mul_(b1).add_(g, alpha=1 - b1)
        self.v.mul_(b2).addcmul_(g, g, value=1 - b2)
        denom = (self.v.clamp(min=self._v_floor).sqrt() / math.sqrt(1 - b2 ** self.steps)).add_(self.eps)
        self.buf.addcdiv_(self.m, denom, value=-self.lr / (1 - b1 ** self.steps))

    def keep(self, rows: torch.Tensor) -> None:
        self.buf = self._adopt(self.buf[rows])
        self.m, self.v = self.m[rows], self.v[rows]


@torch.no_grad()
def store_rows(dest, src, dest_rows: torch.Tensor, src_rows: torch.Tensor) -> None:
    """Copy networks ``src_rows`` of ``src`` into ``dest_rows`` of ``dest`` (BatchedMLPs)."""
    for pd, ps in zip(dest.parameters(), src.parameters()):
        pd[dest_rows] = ps[src_rows]


@torch.no_grad()
def keep_rows(rows: torch.Tensor, *, nets=(), parts=()) -> None:
    """Shrink the working set to ``rows``: the weights of ``BatchedMLP`` networks without
    an optimizer (targets) and every object with a ``keep(rows)`` method (``RowAdam``,
    environment, memory, streams, rule).  Parameters are replaced by new, smaller ones:
    autograd caches a leaf's shape, so resizing ``p.data`` in place is not allowed."""
    for net in nets:
        for plist in (net.weights, net.biases):
            for k, p in enumerate(plist):
                plist[k] = torch.nn.Parameter(p.detach()[rows].clone(), requires_grad=p.requires_grad)
        net.batch = len(rows)
    for part in parts:
        part.keep(rows)



class _TapedMLP(torch.autograd.Function):
    """The whole MLP ``x -> relu(x W1 + b1) -> ... -> h W4 + b4`` of one slot as a single
    autograd node whose backward returns the input gradient only and records every
    layer's ``(input, grad_out)`` on the tape.

    Why no weight gradient here: over a rollout the same weights are applied at every
    slot; letting autograd form and accumulate a ``[B, in, out]`` weight gradient per
    slot makes BPTT memory-bound, so ``Tape.grads`` forms the weight gradients of the
    whole rollout as one batched product over the stacked slots instead.  Why one node:
    what is then left per slot is a handful of tiny ops whose cost is autograd's per-node
    bookkeeping more than arithmetic (a node per layer, per ReLU and per reshape).
    ``params`` (the weights and biases) are inputs only so that the output requires grad
    even when ``x`` does not (the first slot's observation)."""

    @staticmethod
    def forward(ctx, x, part, *params):
        # Detached: the tape must hold no tensor with autograd history.  A taped view of
        # ``x`` would keep ``x``'s graph alive, whose nodes hold the tape: a reference
        # cycle through C++ that Python's GC cannot collect, leaking every rollout's graph.
        h = x.detach().unsqueeze(1)
        hs = [h]  # the input of every layer: the ReLU outputs double as their masks
        last = len(part.W) - 1
        for k, (W, b) in enumerate(zip(part.W, part.b)):
            h = torch.baddbmm(b, h, W)
            if k < last:
                h = h.relu_()  # no graph is recorded here, so in place is safe
                hs.append(h)
        ctx.hs, ctx.part = hs, part
        return h.squeeze(1)

    @staticmethod
    def backward(ctx, g):
        part, hs = ctx.part, ctx.hs
        none = (None,) * (1 + 2 * len(part.W))
        g = g.unsqueeze(1)
        for k in range(len(hs) - 1, -1, -1):
            part.records[k].append((hs[k], g))
            if k == 0 and not ctx.needs_input_grad[0]:
                return (None,) + none
            g = torch.bmm(g, part.Wt[k])
            if k > 0:  # exactly ReluBackward: grad where the ReLU output is > 0
                g = torch.ops.aten.threshold_backward(g, hs[k], 0)
        return (g.squeeze(1),) + none


class _Part:
    """The networks ``rows`` of a tape (None: all), detached and laid out once per
    rollout rather than once per slot (``Wt`` contiguous: the faster backward bmm),
    and the records of the slots evaluated on them."""

    def __init__(self, Ws, bs, rows):
        pick = (lambda t: t.detach()) if rows is None else (lambda t: t.detach()[rows])
        self.rows = rows
        self.W = [pick(W) for W in Ws]
        self.b = [pick(b).unsqueeze(1) for b in bs]
        self.Wt = [W.transpose(1, 2).contiguous() for W in self.W]
        self.records = [[] for _ in Ws]


class Tape:
    """A taped forward of per-scenario MLP weights ``Ws, bs`` (lists of ``[B,in,out]``,
    ``[B,out]``): ``forward(x)`` as often as needed, then ``loss.backward()``, then
    ``grads()`` returns the exact gradients ``(dW, db)`` autograd would have accumulated.

    ``restrict(rows)`` makes the following ``forward`` calls evaluate only the networks
    ``rows`` (indices into the batch, ``x`` then has ``len(rows)`` rows): a rollout can
    drop its finished scenarios and stop paying for them."""

    def __init__(self, Ws, bs):
        self.Ws, self.bs = Ws, bs
        self.params = (*Ws, *bs)
        self.parts = []
        self.restrict(None)

    def restrict(self, rows: torch.Tensor | None) -> None:
        self.part = _Part(self.Ws, self.bs, rows)
        self.parts.append(self.part)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _TapedMLP.apply(x, self.part, *self.params)

    def grads(self, spans=None):
        """``(dW, db)``.  ``spans`` (``[(rows, slots)]``, for a tape that was never
        restricted): contract rows ``rows`` over their first ``slots`` slots only (the
        records hold the slots in the order the backward pass met them: last to first).  A block
        of trials trained with others (``l4v.solve_blocks``) then rounds as alone: its
        later slots hold exact zeros, but a product or sum over more slots is blocked,
        and so rounded, differently."""
        dWs = [torch.zeros_like(W) for W in self.Ws]
        dbs = [torch.zeros(W.shape[0], W.shape[2], dtype=W.dtype) for W in self.Ws]
        if spans is not None and len(self.parts) > 1:
            raise ValueError("Tape.grads: spans need an unrestricted tape (a rollout that kept all its rows)")
        for part in self.parts:
            rows = slice(None) if part.rows is None else part.rows
            for k, rec in enumerate(part.records):
                if not rec:
                    continue
                X = torch.cat([x for x, _ in rec], 1)   # [rows, slots, in]
                G = torch.cat([g for _, g in rec], 1)   # [rows, slots, out]
                if spans is None:
                    dWs[k][rows] += torch.bmm(X.transpose(1, 2), G)
                    dbs[k][rows] += G.sum(1)
                    continue
                for r, T in spans:   # the backward recorded the slots last to first
                    x, g = X[r, X.shape[1] - T:], G[r, G.shape[1] - T:]
                    dWs[k][r] += torch.bmm(x.transpose(1, 2), g)
                    dbs[k][r] += g.sum(1)
        return dWs, dbs
