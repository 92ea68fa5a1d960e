"""Batched per-scenario networks and their optimiser.

Every scenario of a batch owns an independent network: the weights of layer ``k`` are
one tensor ``[B, in, out]`` applied with ``baddbmm``, so one forward pass evaluates all
``B`` networks at once.  Because the batch loss is a sum of per-scenario losses, the
gradient slice ``W.grad[i]`` is exactly scenario ``i``'s own gradient; everything that
acts on gradients (clipping, Adam, stopping) therefore works per scenario, never pooled.
"""
from __future__ import annotations

import math

import torch

from .world import trial_generator

__all__ = ["BatchedMLP", "MaskedAdam", "clip_grad_norm_per_scenario", "HIDDEN"]

HIDDEN = (64, 64, 32)  # the 64-64-32 trunk shared by every learned method in the paper


class BatchedMLP(torch.nn.Module):
    """``B`` independent MLPs ``in -> 64 -> 64 -> 32 -> out`` (ReLU trunk, linear head).

    Initialisation follows the released L4V code: Xavier-uniform trunk weights,
    PyTorch-default biases ``U(+-1/sqrt(fan_in))``; head weights ``U(+-head_scale)``
    and default head biases.  ``trunk_bias="zero"`` and ``head_bias="zero"`` give the
    released A2C/DDPG variant; ``init="torch"`` gives PyTorch's ``nn.Linear`` default
    everywhere (the released DQN).  Scenario ``i``'s initial weights depend only on
    ``(seed, first + i)``.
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
        for i in range(batch):
            g = trial_generator(seed, first + i, stream)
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
        n = len(self.weights)
        for k, (W, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(b.unsqueeze(1), h, W)
            if k < n - 1:
                h = torch.relu(h)
        return h.squeeze(1) if squeeze else h

    def select(self, idx: torch.Tensor) -> "BatchedMLP":
        """A detached copy holding the networks ``idx`` (for evaluation of a subset)."""
        new = object.__new__(BatchedMLP)
        torch.nn.Module.__init__(new)
        new.batch, new.dims = len(idx), self.dims
        new.weights = torch.nn.ParameterList([W.detach()[idx].clone() for W in self.weights])
        new.biases = torch.nn.ParameterList([b.detach()[idx].clone() for b in self.biases])
        return new


def clip_grad_norm_per_scenario(params, max_norm: float) -> torch.Tensor:
    """``torch.nn.utils.clip_grad_norm_`` applied to each scenario's slice on its own.

    Returns the per-scenario pre-clipping global L2 norms ``[B]``."""
    params = [p for p in params if p.grad is not None]
    sq = sum(p.grad.reshape(p.shape[0], -1).pow(2).sum(1) for p in params)
    norm = sq.sqrt()
    coef = (max_norm / (norm + 1e-6)).clamp(max=1.0)
    for p in params:
        p.grad.mul_(coef.view(-1, *([1] * (p.dim() - 1))))
    return norm


class MaskedAdam:
    """Adam(W) whose update can be switched off per scenario.

    ``torch.optim.Adam`` moves a parameter even when its gradient is zero (the moment
    estimates keep pushing), so a stopped scenario must be excluded from the update
    itself, not only from the loss.  ``step(active)`` updates only the scenarios with
    ``active[i]``; their moments and step counts advance, the others stay untouched.
    With every scenario active this is exactly ``torch.optim.AdamW`` (decoupled weight
    decay; ``weight_decay=0`` is plain Adam, as in the released code).
    """

    def __init__(self, params, lr: float = 1e-3, betas=(0.9, 0.999), eps: float = 1e-8,
                 weight_decay: float = 0.0):
        self.params = [p for p in params]
        self.lr, self.betas, self.eps, self.weight_decay = lr, betas, eps, weight_decay
        B = self.params[0].shape[0]
        self.steps = torch.zeros(B, dtype=torch.float64)
        self.m = [torch.zeros_like(p) for p in self.params]
        self.v = [torch.zeros_like(p) for p in self.params]

    def zero_grad(self):
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def step(self, active: torch.Tensor | None = None):
        B = self.steps.shape[0]
        if active is None:
            active = torch.ones(B, dtype=torch.bool)
        if not bool(active.any()):
            return
        b1, b2 = self.betas
        self.steps += active.to(self.steps.dtype)
        t = self.steps.clamp(min=1)
        bc1 = (1 - b1 ** t)
        bc2_sqrt = (1 - b2 ** t).sqrt()
        for p, m, v in zip(self.params, self.m, self.v):
            if p.grad is None:
                continue
            shape = (-1,) * 1 + (1,) * (p.dim() - 1)
            mask = active.view(shape).to(p.dtype)
            g = p.grad
            m.copy_(torch.where(mask.bool(), b1 * m + (1 - b1) * g, m))
            v.copy_(torch.where(mask.bool(), b2 * v + (1 - b2) * g * g, v))
            step_size = (self.lr / bc1).to(p.dtype).view(shape)
            denom = (v.sqrt() / bc2_sqrt.to(p.dtype).view(shape)).add_(self.eps)
            update = step_size * m / denom
            if self.weight_decay:
                update = update + self.lr * self.weight_decay * p
            p.sub_(mask * update)
