"""The paper's adjoint analysis (Sec. IV), made executable.

Reverse-mode AD never forms the per-slot Jacobians; this module does, so that the
paper's statements can be checked directly against them:

* ``closed_loop_gradient``: eqs. (closed_loop_adjoint)-(closed_loop_gradient) with explicit
  Jacobians of one slot, checked against ``autograd_gradient`` (plain BPTT through the
  package's own ``closed_loop_rollout``) and ``finite_difference_directional``
  (Proposition 1: the pathwise gradient is exact for a fixed noise draw);
* ``open_loop_jacobians`` / ``growth_table`` / ``open_loop_growth``: the block structure of
  ``A[t]`` and Proposition 2's linear / quadratic growth of the Jacobian product / open-loop
  co-state along a fixed control sequence;
* ``descent_step_check``: the one-step decrease of Theorem 1 (claim P3).

State, control and slot convention
----------------------------------
``x = [q_x, q_y, d_1..d_N]`` (n = 2+N), ``u = [v, theta, a_1..a_N]`` (the allocation only
with the allocation head; m = 2 or 2+N).  One slot is ``world.step`` (post-move service):

    x[t+1] = f(x[t], u[t]; xi[t]):  q[t+1] = q[t] + v [cos theta, sin theta],
                                     d[t+1] = max(0, d[t] - tau R(q[t+1]; xi[t])),

and the policy sees ``observe(q, users - q, d)``, a function of ``x`` only.  The
objective of the checks is ``J = sum_{t=1..T} sum_i d_i[t]`` over a fixed number of slots
``T`` (no early stop) with a fixed channel draw.

Because ``x[t+1]`` is the first state that pays for ``u[t]``, the paper's stage cost is
taken *post-move*: ``ell_theta(x) = L(F_theta(x))`` with ``F_theta(x) = f(x, pi_theta(x))``
and ``L(x) = sum_i d_i``, so that ``J = sum_{t=0..T-1} ell_theta(x[t])`` has exactly the
paper's form (sum from ``t = 0`` to ``T-1``, ``lambda[T] = 0``) and ``ell`` depends on
``theta`` through the action.  The co-state is then the cost-to-go sensitivity
``lambda[t] = d/dx[t] sum_{s>=t} ell(x[s]) = d/dx[t] sum_{s>t} L(x[s])``: it excludes the
backlog ``L(x[t])`` already paid at ``t`` (the pre-move convention's co-state is this plus
``grad L = [0, 0, 1..1]``).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pandas as pd
import torch
from torch.func import functional_call, jacrev

from paper_artifact.world.model import Scenarios, WorldConfig, closed_loop_rollout, fading, observe, step

__all__ = ["SlotJacobians", "slot_jacobians", "adjoint_sweep", "closed_loop_gradient",
           "autograd_gradient", "finite_difference_directional", "rollout_cost",
           "open_loop_jacobians", "growth_table", "open_loop_growth", "loglog_slope",
           "descent_step_check", "flat_parameters"]

DT = torch.float64  # every check is done in double precision


# ---------------------------------------------------------------------------
# The policy as a function of a flat parameter vector
# ---------------------------------------------------------------------------

def _check_single(policy, scenario: Scenarios, world: WorldConfig) -> None:
    scenario.check_world(world)
    if len(scenario) != 1 or policy.mlp.batch != 1:
        raise ValueError(f"adjoint: expects one scenario and a policy of batch 1, got "
                         f"{len(scenario)} scenarios and batch {policy.mlp.batch}")


def flat_parameters(policy) -> tuple[torch.Tensor, list]:
    """The policy's parameters as one float64 vector theta, plus ``(name, shape)`` to undo it
    (order: ``policy.mlp.named_parameters()``)."""
    named = list(policy.mlp.named_parameters())
    theta = torch.cat([p.detach().to(DT).reshape(-1) for _, p in named])
    return theta, [(name, p.shape) for name, p in named]


def _unflatten(theta: torch.Tensor, layout) -> dict:
    out, i = {}, 0
    for name, shape in layout:
        n = math.prod(shape)
        out[name] = theta[i:i + n].reshape(shape)
        i += n
    return out


def _act(policy, theta, layout, obs) -> dict:
    # The real ``L4VPolicy.act`` head on the real ``BatchedMLP.forward``, with the weights
    # swapped for ``theta`` so that torch.func can differentiate with respect to them.
    params = _unflatten(theta, layout)
    return policy.act(obs, lambda o: functional_call(policy.mlp, params, (o,)))


def _u_of(a: dict) -> torch.Tensor:
    """Action dict of one scenario -> control vector u = [v, theta, a...]."""
    parts = [a["speed"].reshape(1), a["heading"].reshape(1)]
    if "alloc" in a:
        parts.append(a["alloc"].reshape(-1))
    return torch.cat(parts)


# ---------------------------------------------------------------------------
# One slot: f(x, u), L, pi_theta(x) on unbatched vectors
# ---------------------------------------------------------------------------

def _f(x, u, users, xi_t, world):
    """x[t+1] = f(x[t], u[t]) via ``world.step`` (batch of one)."""
    alloc = u[2:][None] if u.shape[0] > 2 else None
    q, d, _, _ = step(x[None, :2], x[None, 2:], users, u[0:1], u[1:2], world, alloc,
                      None if xi_t is None else xi_t[None])
    return torch.cat((q[0], d[0]))


def _pi(x, theta, policy, layout, users):
    """u[t] = pi_theta(x[t]) through the package's observation encoding."""
    q, d = x[None, :2], x[None, 2:]
    return _u_of(_act(policy, theta, layout, observe(q, users - q.unsqueeze(-2), d)))


class SlotJacobians(NamedTuple):
    """Per-slot Jacobians along one closed-loop rollout, slot t = 0..T-1 (n = 2+N)."""

    x: torch.Tensor        # [T+1, n]   states x[0..T]
    u: torch.Tensor        # [T, m]     controls u[t] = pi_theta(x[t])
    A: torch.Tensor        # [T, n, n]  open-loop df/dx
    B: torch.Tensor        # [T, n, m]  open-loop df/du
    K: torch.Tensor        # [T, m, n]  policy-state Jacobian d pi / dx
    P: torch.Tensor        # [T, m, p]  policy-parameter Jacobian d pi / d theta
    ell_x_open: torch.Tensor  # [T, n]  d ell / dx at fixed u   (ell = L(f(x, u)))
    ell_u: torch.Tensor    # [T, m]     d ell / du
    ell: torch.Tensor      # [T]        stage costs, J = ell.sum()

    # Closed-loop Jacobians of F_theta(x) = f(x, pi_theta(x)) and ell_theta(x): the policy
    # feeds the state back, so a state perturbation also moves the action (the "B K" term).
    @property
    def F_x(self):
        return self.A + self.B @ self.K

    @property
    def F_theta(self):
        return self.B @ self.P

    @property
    def ell_x(self):
        return self.ell_x_open + (self.ell_u.unsqueeze(1) @ self.K).squeeze(1)

    @property
    def ell_theta(self):
        return (self.ell_u.unsqueeze(1) @ self.P).squeeze(1)


def slot_jacobians(policy, scenario: Scenarios, world: WorldConfig, slots: int,
                   noise: torch.Tensor | None = None) -> SlotJacobians:
    """Roll ``policy`` for ``slots`` slots and return every slot's explicit Jacobians.

    ``jacrev`` is applied to ONE slot at a time (to ``[f, L(f)]`` w.r.t. ``(x, u)`` and to
    ``pi`` w.r.t. ``(x, theta)``): nothing is differentiated across slots, that coupling is
    left to ``adjoint_sweep``.  The closed-loop Jacobians of ``F_theta`` and ``ell_theta`` are
    assembled from these by the chain rule (properties ``F_x`` etc.), which keeps the paper's
    open-loop ``A[t], B[t]`` visible next to the feedback term ``B[t] K[t]``.  ``noise`` is ``[1, >=slots, N, 3]`` standard normals.
    """
    _check_single(policy, scenario, world)
    theta, layout = flat_parameters(policy)
    users = scenario.users.to(DT)
    xi = fading(None if noise is None else noise.to(DT), world)

    def f_and_cost(x, u, xi_t):
        y = _f(x, u, users, xi_t, world)
        return torch.cat((y, y[2:].sum().reshape(1)))  # [x[t+1]; ell]

    jac_f = jacrev(f_and_cost, argnums=(0, 1))
    jac_pi = jacrev(lambda x, th: _pi(x, th, policy, layout, users), argnums=(0, 1))
    x = torch.cat((scenario.start[0], scenario.demand[0])).to(DT)
    n = x.shape[0]
    xs, us, As, Bs, Ks, Ps, lxs, lus, ells = [x], [], [], [], [], [], [], [], []
    for t in range(slots):
        xi_t = None if xi is None else xi[0, t]
        with torch.no_grad():
            u = _pi(x, theta, policy, layout, users)
            y = f_and_cost(x, u, xi_t)
        Jx, Ju = jac_f(x, u, xi_t)     # [(n+1), n], [(n+1), m]
        Kt, Pt = jac_pi(x, theta)      # [m, n], [m, p]
        As.append(Jx[:n]), Bs.append(Ju[:n]), lxs.append(Jx[n]), lus.append(Ju[n])
        Ks.append(Kt), Ps.append(Pt), us.append(u), ells.append(y[n])
        x = y[:n]
        xs.append(x)
    st = torch.stack
    return SlotJacobians(st(xs), st(us), st(As), st(Bs), st(Ks), st(Ps), st(lxs), st(lus), st(ells))


def adjoint_sweep(ell_x, ell_theta, F_x, F_theta):
    """The backward sweep of eqs. (closed_loop_adjoint)-(closed_loop_gradient):

        lambda[T] = 0,
        lambda[t] = d ell/dx[t] + F_x[t]^T lambda[t+1],                      t = T-1..0,
        grad      = sum_t  d ell/d theta[t] + F_theta[t]^T lambda[t+1].

    Returns (co-state ``[T+1, n]``, gradient ``[p]``)."""
    T, n = ell_x.shape
    lam = [torch.zeros(n, dtype=ell_x.dtype)]
    grad = torch.zeros(ell_theta.shape[1], dtype=ell_x.dtype)
    for t in reversed(range(T)):
        nxt = lam[0]  # lambda[t+1]
        grad = grad + ell_theta[t] + F_theta[t].T @ nxt
        lam.insert(0, ell_x[t] + F_x[t].T @ nxt)
    return torch.stack(lam), grad


def closed_loop_gradient(policy, scenario: Scenarios, world: WorldConfig, slots: int,
                         noise: torch.Tensor | None = None):
    """``(dJ/dtheta [p], J)`` by the explicit closed-loop discrete adjoint (float64).

    ``theta`` is the policy's parameters flattened in ``policy.mlp.named_parameters()``
    order; ``J = sum_{t=1..T} sum_i d_i[t]`` with ``T = slots`` and the draw ``noise``.
    """
    jac = slot_jacobians(policy, scenario, world, slots, noise)
    _, grad = adjoint_sweep(jac.ell_x, jac.ell_theta, jac.F_x, jac.F_theta)
    return grad, jac.ell.sum()


# ---------------------------------------------------------------------------
# Independent references: BPTT and finite differences
# ---------------------------------------------------------------------------

def rollout_cost(policy, scenario: Scenarios, world: WorldConfig, slots: int,
                 noise: torch.Tensor | None = None, theta: torch.Tensor | None = None):
    """J(theta) through the package's own ``closed_loop_rollout`` (not this module's slot).

    The rollout freezes a mission once its backlog is below ``success_tol * N``; the check
    objective has no early stop, so the tolerance is made negligible: the freeze then only
    triggers once every backlog is exactly 0, after which J and its gradient no longer change.
    """
    _check_single(policy, scenario, world)
    th0, layout = flat_parameters(policy)
    theta = th0 if theta is None else theta
    no_stop = world.replace(success_tol=1e-300)
    roll, _ = closed_loop_rollout(lambda obs: _act(policy, theta, layout, obs),
                                  scenario.to(DT), no_stop, slots=slots,
                                  noise=None if noise is None else noise.to(DT),
                                  stop_when_done=False)
    return roll.backlog[0, 1:].sum()


def autograd_gradient(policy, scenario: Scenarios, world: WorldConfig, slots: int,
                      noise: torch.Tensor | None = None):
    """``(dJ/dtheta, J)`` by plain reverse-mode AD (BPTT) through ``closed_loop_rollout``."""
    theta = flat_parameters(policy)[0].requires_grad_()
    J = rollout_cost(policy, scenario, world, slots, noise, theta)
    (grad,) = torch.autograd.grad(J, theta)
    return grad, J.detach()


def finite_difference_directional(policy, scenario: Scenarios, world: WorldConfig, slots: int,
                                  directions: torch.Tensor, noise: torch.Tensor | None = None,
                                  eps: float = 1e-6) -> torch.Tensor:
    """Central differences ``(J(theta + eps u) - J(theta - eps u)) / (2 eps)`` for each row
    ``u`` of ``directions [k, p]``; compare with ``directions @ grad``.

    ``eps`` is small because J is only piecewise smooth (ReLU trunk, distance clamp, backlog
    clip): a larger step is more likely to straddle a kink."""
    theta = flat_parameters(policy)[0]
    out = []
    with torch.no_grad():
        for u in directions.to(DT):
            hi = rollout_cost(policy, scenario, world, slots, noise, theta + eps * u)
            lo = rollout_cost(policy, scenario, world, slots, noise, theta - eps * u)
            out.append((hi - lo) / (2 * eps))
    return torch.stack(out)


# ---------------------------------------------------------------------------
# Proposition 2: open-loop Jacobian products and co-state
# ---------------------------------------------------------------------------

def open_loop_jacobians(scenario: Scenarios, world: WorldConfig, speed, heading, alloc=None,
                        noise=None) -> torch.Tensor:
    """``A[t] = df/dx[t]`` (``[T, n, n]``, float64) along a FIXED control sequence.

    ``speed, heading`` are ``[T]`` or ``[1, T]``, ``alloc`` ``[(1,) T, N]``, ``noise``
    ``[(1,) >=T, N, 3]`` standard normals; the controls are replayed open loop from
    ``scenario``'s start, one ``jacrev`` per slot."""
    scenario.check_world(world)
    N = world.num_users
    f64 = lambda z: None if z is None else torch.as_tensor(z).detach().to(DT)
    speed, heading = f64(speed).reshape(-1), f64(heading).reshape(-1)  # [1, T] or [T] -> [T]
    alloc = None if alloc is None else f64(alloc).reshape(-1, N)
    xi = fading(None if noise is None else f64(noise).reshape(-1, N, 3), world)
    users = scenario.users[:1].to(DT)
    jac_f = jacrev(lambda x, u, xi_t: _f(x, u, users, xi_t, world))
    x = torch.cat((scenario.start[0], scenario.demand[0])).to(DT)
    A = []
    for t in range(speed.shape[0]):
        u = torch.cat((speed[t:t + 1], heading[t:t + 1], *(() if alloc is None else (alloc[t],))))
        xi_t = None if xi is None else xi[t]
        A.append(jac_f(x, u, xi_t))
        x = _f(x, u, users, xi_t, world)
    return torch.stack(A)


def growth_table(A: torch.Tensor) -> pd.DataFrame:
    """Proposition 2's quantities for a stack of open-loop Jacobians ``A [T, n, n]``.

    Block structure (state ``x = [q, d]``, controls fixed):

        A[t] = [[ I_2 ,  0  ],      C[t] = -tau * 1{active} * dR(q[t+1])/dq   (N x 2),
                [ C[t], D[t] ]],    D[t] = diag(1{d_i[t] - tau R_i > 0}),  entries in {0, 1},

    because the move is a translation (dq[t+1]/dq[t] = I, q ignores d), the rate depends on
    the position only, and the backlog clip either passes or kills each d_i.  A product of
    k such matrices is ``[[I, 0], [S, D...D]]`` with ``S = sum_s D[T-1]...D[s+1] C[s]``, so
    its 2-norm is at most ``1 + sum_s ||C[s]|| <= 1 + k max||C||``: linear in k, never
    geometric (||D...D|| <= 1).

    The open-loop co-state is the sensitivity of the cost-to-go ``sum_{s=t..T} L(x[s])``:
    ``lambda[T] = grad L``, ``lambda[t] = grad L + A[t]^T lambda[t+1]`` (``grad L = [0,0,1..1]``),
    i.e. ``lambda[t] = sum_{j=t..T} (A[j-1]...A[t])^T grad L``: k+1 terms of linear size, O(k^2).

    One row per slot t = 0..T-1, ``k = T - t`` factors:
    ``prod_norm`` = ||A[T-1]...A[t]||_2, ``prod_bound`` = 1 + sum_{s>=t} ||C[s]||_2,
    ``costate_norm`` = ||lambda[t]||_2,
    ``costate_bound`` = sqrt(N) sum_{j=t..T} (1 + sum_{t<=s<j} ||C[s]||_2),
    ``C_norm`` = ||C[t]||_2, ``D_active`` = number of unit entries of D[t].
    """
    T, n = A.shape[:2]
    N = n - 2
    C_norm = torch.linalg.matrix_norm(A[:, 2:, :2], ord=2)
    gL = torch.cat((torch.zeros(2, dtype=A.dtype), torch.ones(N, dtype=A.dtype)))
    prod, lam, rows = torch.eye(n, dtype=A.dtype), gL.clone(), []
    for t in reversed(range(T)):
        prod = prod @ A[t]            # A[T-1] ... A[t]
        lam = gL + A[t].T @ lam       # lambda[t] from lambda[t+1]
        rows.append(dict(t=t, k=T - t, prod_norm=float(torch.linalg.matrix_norm(prod, ord=2)),
                         costate_norm=float(lam.norm()), C_norm=float(C_norm[t]),
                         D_active=int((torch.diagonal(A[t, 2:, 2:]) == 1).sum())))
    df = pd.DataFrame(rows[::-1])
    tail = np.append(np.cumsum(df["C_norm"].to_numpy()[::-1])[::-1], 0.0)  # sum_{s>=t}, tail[T]=0
    df["prod_bound"] = 1.0 + tail[:T]
    # ||A[j-1]...A[t]|| <= 1 + sum_{t<=s<j} ||C[s]|| = 1 + tail[t] - tail[j]
    df["costate_bound"] = [math.sqrt(N) * np.sum(1.0 + tail[t] - tail[t:]) for t in range(T)]
    return df


def open_loop_growth(scenario: Scenarios, world: WorldConfig, speed, heading, alloc=None,
                     noise=None) -> pd.DataFrame:
    """Proposition 2 along a fixed open-loop control sequence (e.g. a policy's executed
    actions): ``growth_table(open_loop_jacobians(...))``; see both for shapes and columns."""
    return growth_table(open_loop_jacobians(scenario, world, speed, heading, alloc, noise))


def loglog_slope(k, y, k_min: int = 1) -> float:
    """Least-squares slope of log y against log k over ``k >= k_min`` (the growth order)."""
    k, y = np.asarray(k, dtype=float), np.asarray(y, dtype=float)
    m = k >= k_min
    return float(np.polyfit(np.log(k[m]), np.log(y[m]), 1)[0])


# ---------------------------------------------------------------------------
# Theorem 1 / claim P3: one full-gradient step
# ---------------------------------------------------------------------------

def descent_step_check(policy, scenario: Scenarios, world: WorldConfig, slots: int, zeta,
                       noise: torch.Tensor | None = None):
    """One plain step ``theta - zeta grad J`` (the policy itself is left unchanged).

    Returns ``(J_before, J_after, zeta/2 ||grad||^2)``: Theorem 1's descent lemma says
    ``J_after <= J_before - zeta/2 ||grad||^2`` whenever ``zeta <= 1/L_g`` locally.  A
    sequence of step sizes gives one such triple per step, from one gradient (the
    explicit adjoint is the expensive part)."""
    grad, J0 = closed_loop_gradient(policy, scenario, world, slots, noise)
    theta = flat_parameters(policy)[0]
    out = []
    for z in np.atleast_1d(np.asarray(zeta, dtype=float)):
        with torch.no_grad():
            J1 = rollout_cost(policy, scenario, world, slots, noise, theta - float(z) * grad)
        out.append((float(J0), float(J1), float(0.5 * z * grad.dot(grad))))
    return out[0] if np.ndim(zeta) == 0 else out
