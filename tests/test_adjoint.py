"""Executable checks of the paper's Sec. IV (``paper_artifact.world.adjoint``), all in float64.

* eqs. (closed_loop_adjoint)-(closed_loop_gradient) with explicit per-slot Jacobians equal
  plain BPTT and central finite differences (Proposition 1), and dropping either the
  stage-cost term or the policy-feedback term of the recursion is detected;
* Proposition 2: block structure of A[t], linear product / quadratic co-state growth on
  real rollouts (a trained policy's executed actions), and a geometric negative control;
* Theorem 1 / claim P3: one small full-gradient step decreases J by at least zeta/2 ||g||^2.
"""
import math

import pytest
import torch

from paper_artifact.world import adjoint as adj
from paper_artifact.methods import l4v
from paper_artifact.methods.l4v import L4VPolicy
from paper_artifact.methods.nets import BatchedMLP
from paper_artifact.world.model import (Scenarios, WorldConfig, closed_loop_rollout, completion_slots,
                                        obs_dim, rollout, sample_channel_noise, sample_scenarios)

torch.set_num_threads(1)
F64 = torch.float64
FADING = WorldConfig(kappa=0.15, rician_k=6.0)

# name: (world, allocation head, head init scale (None = Xavier, strong state feedback),
#        layout index, slots)
CASES = {
    "deterministic": (WorldConfig(), False, 0.01, 0, 40),
    "fading+alloc": (FADING, True, 0.01, 1, 50),
    "alloc+strong-feedback": (WorldConfig(), True, None, 2, 30),
}


def make_case(name):
    world, alloc, head_scale, index, slots = CASES[name]
    N = world.num_users
    scenario = sample_scenarios(world, 3, seed=11, dtype=F64)[index]
    mlp = BatchedMLP(1, obs_dim(N), 2 + (N if alloc else 0), seed=7, first=index,
                     head_scale=head_scale, dtype=F64)
    noise = (None if world.deterministic_channel else
             sample_channel_noise(world, 1, slots, seed=5, first=index, dtype=F64))
    return L4VPolicy(mlp, world, alloc), scenario, world, slots, noise


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    policy, scenario, world, slots, noise = make_case(request.param)
    g_adj, J_adj = adj.closed_loop_gradient(policy, scenario, world, slots, noise)
    g_ad, J_ad = adj.autograd_gradient(policy, scenario, world, slots, noise)
    return dict(name=request.param, args=(policy, scenario, world, slots), noise=noise,
                g_adj=g_adj, J_adj=J_adj, g_ad=g_ad, J_ad=J_ad)


def rel_err(a, b):
    return float((a - b).norm() / b.norm())


# ---------------------------------------------------------------------------
# Closed-loop adjoint == BPTT == finite differences
# ---------------------------------------------------------------------------

def test_adjoint_equals_autograd(case):
    # Same objective from two independent rollouts (this module's slot vs closed_loop_rollout)
    assert float(case["J_adj"]) == pytest.approx(float(case["J_ad"]), rel=1e-12)
    assert float(case["g_ad"].norm()) > 1.0  # a non-trivial gradient
    torch.testing.assert_close(case["g_adj"], case["g_ad"], rtol=1e-8,
                               atol=1e-10 * float(case["g_ad"].abs().max()))


def test_gradients_match_central_differences(case):
    policy, scenario, world, slots = case["args"]
    gen = torch.Generator().manual_seed(0)
    U = torch.randn(3, case["g_ad"].numel(), generator=gen, dtype=F64)
    U = U / U.norm(dim=1, keepdim=True)
    fd = adj.finite_difference_directional(policy, scenario, world, slots, U, case["noise"])
    for g in (case["g_adj"], case["g_ad"]):
        torch.testing.assert_close(U @ g, fd, rtol=1e-5, atol=1e-7)


def test_costate_is_state_sensitivity():
    # lambda[0] = dJ/dx[0]: perturb the initial state (start position and demand) in BPTT.
    policy, scenario, world, slots, noise = make_case("fading+alloc")
    start = scenario.start.clone().requires_grad_()
    demand = scenario.demand.clone().requires_grad_()
    J = adj.rollout_cost(policy, Scenarios(scenario.users, demand, start), world, slots, noise)
    dq, dd = torch.autograd.grad(J, (start, demand))
    jac = adj.slot_jacobians(policy, scenario, world, slots, noise)
    lam, _ = adj.adjoint_sweep(jac.ell_x, jac.ell_theta, jac.F_x, jac.F_theta)
    torch.testing.assert_close(lam[0], torch.cat((dq[0], dd[0])), rtol=1e-8, atol=1e-10)
    assert torch.all(lam[-1] == 0)  # lambda[T] = 0: no terminal cost


@pytest.mark.parametrize("name", ["deterministic", "alloc+strong-feedback"])
def test_planted_bugs_are_detected(name):
    # The comparison above has power: each omitted term of the recursion moves the result
    # far outside its tolerance (rtol 1e-8).
    policy, scenario, world, slots, noise = make_case(name)
    g_ad, _ = adj.autograd_gradient(policy, scenario, world, slots, noise)
    jac = adj.slot_jacobians(policy, scenario, world, slots, noise)
    _, g = adj.adjoint_sweep(jac.ell_x, jac.ell_theta, jac.F_x, jac.F_theta)
    assert rel_err(g, g_ad) < 1e-10
    _, no_ell_x = adj.adjoint_sweep(torch.zeros_like(jac.ell_x), jac.ell_theta, jac.F_x, jac.F_theta)
    assert rel_err(no_ell_x, g_ad) > 0.5
    # open-loop adjoint (A[t] instead of A[t] + B[t] K[t]; ell's feedback term dropped too):
    # the paper's point that the closed-loop recursion is needed
    _, open_loop = adj.adjoint_sweep(jac.ell_x_open, jac.ell_theta, jac.A, jac.F_theta)
    assert rel_err(open_loop, g_ad) > 1e-3
    _, no_ell_theta = adj.adjoint_sweep(jac.ell_x, torch.zeros_like(jac.ell_theta), jac.F_x,
                                        jac.F_theta)
    assert rel_err(no_ell_theta, g_ad) > 1e-3


# ---------------------------------------------------------------------------
# Proposition 2
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def trained():
    """A briefly trained L4V policy's executed mission on one default layout."""
    world = WorldConfig()
    scenario = sample_scenarios(world, 1, seed=2, dtype=F64)
    sol = l4v.solve(scenario, world.replace(horizon=150), seed=0, max_updates=20)
    T = int(completion_slots(sol.trajectories["backlog"], world)[0])
    assert T < 150  # the mission completes
    return world, scenario, sol.trajectories, T


def assert_prop2(df, N):
    k = df["k"].to_numpy()
    # exact block-triangular bound 1 + sum_{s>=t} ||C[s]||, and the brief's 2 + k max||C||
    assert (df["prod_norm"] <= df["prod_bound"] * (1 + 1e-12)).all()
    assert (df["prod_norm"] <= 2 + k * df["C_norm"].max()).all()
    assert (df["costate_norm"] <= df["costate_bound"] * (1 + 1e-12)).all()
    assert (df["costate_norm"] <= math.sqrt(N) * (k + 1) * (2 + k * df["C_norm"].max())).all()
    assert adj.loglog_slope(k, df["prod_norm"]) <= 1.2
    assert adj.loglog_slope(k, df["costate_norm"]) <= 2.2


def test_block_structure(trained):
    world, scenario, tr, T = trained
    A = adj.open_loop_jacobians(scenario, world, tr["speed"][:, :T], tr["heading"][:, :T])
    eye = torch.eye(2, dtype=F64).expand(T, 2, 2)
    assert torch.equal(A[:, :2, :2], eye) and torch.all(A[:, :2, 2:] == 0)
    D = A[:, 2:, 2:]
    assert torch.equal(D, torch.diag_embed(torch.diagonal(D, dim1=1, dim2=2)))
    assert torch.all((D == 0) | (D == 1))
    assert (D == 0).any() and (D == 1).any()  # users finish during the mission
    assert float(A[:, 2:, :2].abs().max()) > 1e-3  # C[t] is not trivially zero


def test_prop2_on_trained_mission(trained):
    world, scenario, tr, T = trained
    df = adj.open_loop_growth(scenario, world, tr["speed"][:, :T], tr["heading"][:, :T])
    assert len(df) == T and df["k"].tolist() == list(range(T, 0, -1))
    assert_prop2(df, world.num_users)
    # Over the whole mission the last slot's D = 0 kills the lower-left block (norm 1), so
    # also check horizons that end while users are still being served: the products are
    # then non-trivial and still obey the bounds.
    A = adj.open_loop_jacobians(scenario, world, tr["speed"][:, :T], tr["heading"][:, :T])
    peaks = []
    for horizon in (T // 4, T // 2, 3 * T // 4, T - 1):
        sub = adj.growth_table(A[:horizon])
        assert_prop2(sub, world.num_users)
        peaks.append(sub["prod_norm"].max())
    assert max(peaks) > 1.5


def test_growth_table_matches_direct_computation(trained):
    # The table's entries themselves: the product by explicit multiplication, and the
    # open-loop co-state as BPTT's sensitivity of sum_{s=t..T} L(x[s]) to x[t], re-rolled
    # from x[t] with the remaining controls (world.rollout, not this module).
    world, scenario, tr, T = trained
    speed, heading = tr["speed"][:, :T - 1], tr["heading"][:, :T - 1]
    T = T - 1
    A = adj.open_loop_jacobians(scenario, world, speed, heading)
    df = adj.growth_table(A)
    states = torch.cat((tr["positions"][0], tr["backlog"][0]), -1)  # x[t], t = 0..T
    for t in (0, T // 3, 2 * T // 3, T - 1):
        prod = torch.eye(A.shape[1], dtype=F64)
        for s in range(t, T):
            prod = A[s] @ prod
        assert df["prod_norm"][t] == pytest.approx(float(torch.linalg.matrix_norm(prod, ord=2)),
                                                   rel=1e-12)
        x = states[t].clone().requires_grad_()
        sub = Scenarios(scenario.users, x[None, 2:], x[None, :2])
        J = rollout(sub, world, speed[:, t:], heading[:, t:]).backlog.sum()
        (lam,) = torch.autograd.grad(J, x)
        assert df["costate_norm"][t] == pytest.approx(float(lam.norm()), rel=1e-10)


def test_prop2_worst_case_is_linear(trained):
    # Same flown trajectory (mission, then hovering), demand x100 so no user ever finishes:
    # D[t] = I for all t and the lower-left block accumulates every C[s]: the product really
    # grows (about linearly), and stays within the linear / quadratic bounds.  (The co-state's
    # quadratic part, sum_j S_j^T 1, only dominates for k >> 1/||C||, beyond this horizon.)
    world, scenario, tr, _ = trained
    heavy = Scenarios(scenario.users, 100 * scenario.demand, scenario.start)
    A = adj.open_loop_jacobians(heavy, world, tr["speed"][:, :150], tr["heading"][:, :150])
    assert torch.all(torch.diagonal(A[:, 2:, 2:], dim1=1, dim2=2) == 1)
    df = adj.growth_table(A)
    assert_prop2(df, world.num_users)
    assert adj.loglog_slope(df["k"], df["prod_norm"], k_min=30) >= 0.5    # it does grow
    assert adj.loglog_slope(df["k"], df["costate_norm"], k_min=30) >= 1.0


def test_prop2_checks_reject_geometric_growth(trained):
    # Negative control: with D[t] = 1.03 I (an expanding backlog map, not the clip's 0/1) the
    # product grows geometrically and the same checks must fail -- so they can fail.
    world, scenario, tr, _ = trained
    heavy = Scenarios(scenario.users, 100 * scenario.demand, scenario.start)
    A = adj.open_loop_jacobians(heavy, world, tr["speed"][:, :150], tr["heading"][:, :150])
    A[:, 2:, 2:] *= 1.03
    with pytest.raises(AssertionError):
        assert_prop2(adj.growth_table(A), world.num_users)


def test_open_loop_growth_with_fading_and_allocation():
    # Executed actions of an allocation policy under a fixed fading draw (closed-loop rollout).
    N, slots = FADING.num_users, 120
    scenario = sample_scenarios(FADING, 1, seed=3, dtype=F64)
    policy = L4VPolicy(BatchedMLP(1, obs_dim(N), 2 + N, seed=1, dtype=F64), FADING, True)
    noise = sample_channel_noise(FADING, 1, slots, seed=4, dtype=F64)
    with torch.no_grad():
        _, acts = closed_loop_rollout(policy, scenario, FADING, slots=slots, noise=noise)
    df = adj.open_loop_growth(scenario, FADING, acts["speed"], acts["heading"], acts["alloc"], noise)
    assert (df["C_norm"] > 0).any()
    assert_prop2(df, N)


# ---------------------------------------------------------------------------
# Theorem 1 / claim P3
# ---------------------------------------------------------------------------

def test_descent_step():
    policy, scenario, world, slots, noise = make_case("fading+alloc")
    J0, J1, half_step = adj.descent_step_check(policy, scenario, world, slots, 1e-6, noise)
    assert J1 <= J0 - half_step
    # first order: the decrease is zeta ||g||^2 (twice the guaranteed amount), up to O(zeta^2)
    assert (J0 - J1) / (2 * half_step) == pytest.approx(1.0, abs=0.01)
    # a step far beyond 1/L_g breaks the inequality, so the check is not vacuous
    J0, J1, half_step = adj.descent_step_check(policy, scenario, world, slots, 1e-2, noise)
    assert J1 > J0 - half_step
