"""M AAVs under one radio budget: M = 1 is the single-AAV model exactly, the fleet lower
bound is a bound (many random feasible fleet trajectories), the budget is global, and
fleet L4V at M = 1 is l4v.solve."""
import math

import numpy as np
import pytest
import torch

from paper_artifact.world import fleet as F
from paper_artifact.world.bounds import completion_lower_bound
from paper_artifact.methods import l4v, l4v_fleet
from paper_artifact.world.solution import fleet_mission_metrics, mission_metrics
from paper_artifact.world.model import (WorldConfig, closed_loop_rollout, completion_slots, evaluation_draws,
                                        fading, observe, sample_scenarios, step)

FADING = WorldConfig(num_users=3, area_size=4.0, kappa=0.15, rician_k=6.0, horizon=80)


def _policy(N, M, seed=0, alloc=True):
    g = torch.Generator().manual_seed(seed)
    W = torch.randn(F.obs_dim(N, M), 2 * M + (M * N if alloc else 0), generator=g) * 0.3

    def act(obs):
        out = obs @ W
        a = {"heading": math.pi * torch.tanh(out[:, 0:2 * M:2]), "speed": 0.2 * torch.sigmoid(out[:, 1:2 * M:2])}
        if alloc:
            a["alloc"] = torch.softmax(out[:, 2 * M:], -1).unflatten(-1, (M, N))
        return a
    return act


def test_one_aav_is_the_single_aav_model_exactly():
    s = sample_scenarios(FADING, 4, seed=3)
    eps = evaluation_draws(FADING, 4, 1, seed=3)[:, 0]
    fe = F.fleet_evaluation_draws(FADING, 4, 1, 1, seed=3)[:, 0]
    assert torch.equal(fe[:, :, 0], eps)                      # AAV 0's links: the single-AAV draw
    xi = fading(eps, FADING)
    q = torch.randn(4, 2)
    alloc = torch.softmax(torch.randn(4, 3), -1)
    sp, hd = torch.rand(4) * 0.2, torch.randn(4)
    one = step(q, s.demand, s.users, sp, hd, FADING, alloc, xi[:, 0])
    many = F.step(q[:, None], s.demand, s.users, sp[:, None], hd[:, None], FADING, alloc[:, None], xi[:, 0, None])
    assert torch.equal(one[0], many[0][:, 0]) and torch.equal(one[1], many[1]) and torch.equal(one[2], many[2])
    assert torch.equal(observe(one[0], one[3], one[1]), F.observe(many[0], many[3], many[1]))
    # the closed loop and its metrics, with a policy that allocates
    pol = _policy(3, 1)
    single = lambda o: {k: v[:, 0] for k, v in pol(o).items()}   # noqa: E731
    r1, a1 = closed_loop_rollout(single, s, FADING, noise=eps)
    rM, aM = F.closed_loop_rollout(pol, s, FADING, F.starts(s, 1), noise=fe)
    assert torch.equal(r1.positions, rM.positions[:, :, 0]) and torch.equal(r1.backlog, rM.backlog)
    assert torch.equal(a1["alloc"], aM["alloc"][:, :, 0])
    kw = dict(train_seconds=0.0, exec_seconds=0.0, updates=0, allocation="free")
    m1 = mission_metrics(s, FADING, r1, noise=eps, **kw)
    mM = fleet_mission_metrics(s, FADING, rM, F.starts(s, 1), noise=fe, **kw)
    assert m1.equals(mM[m1.columns]) and (mM.fleet_distance == m1.path_length).all()
    assert mM.min_separation.isna().all() and not mM.collided.any()
    for allocation in ("equal", "free"):
        assert torch.equal(completion_lower_bound(s, FADING, noise=eps, allocation=allocation),
                           F.lower_bound(s, FADING, F.starts(s, 1), noise=fe, allocation=allocation))


def test_one_global_budget_and_independent_links():
    s = sample_scenarios(FADING, 2, seed=0)
    q = F.starts(s, 2)
    rel = s.users.unsqueeze(1) - q.unsqueeze(-2)
    # all budget on AAV 0: the fleet serves exactly what one AAV with that allocation serves
    a1 = torch.softmax(torch.randn(2, 3), -1)
    fleet_alloc = torch.stack((a1, torch.zeros_like(a1)), 1)
    single = F.link_rates(rel[:, :1], a1[:, None], None, FADING).sum(1)
    assert torch.allclose(F.link_rates(rel, fleet_alloc, None, FADING).sum(1), single)
    # equal split over all M N pairs: two co-located AAVs serve what one AAV serves
    assert torch.allclose(F.link_rates(rel, None, None, FADING).sum(1), F.link_rates(rel[:, :1], None, None, FADING).sum(1))
    n = F.fleet_noise(FADING, 2, 3, 10, seed=0)
    assert n.shape == (2, 10, 3, 3, 3)
    assert not torch.equal(n[:, :, 0], n[:, :, 1]) and not torch.equal(n[:, :, 1], n[:, :, 2])
    assert torch.equal(F.fleet_noise(FADING, 1, 3, 10, seed=0, first=1)[0], n[1])   # per trial
    with pytest.raises(ValueError, match="fleet"):
        F.starts(s, 0)


@pytest.mark.parametrize("allocation", ["free", "equal"])
def test_fleet_lower_bound_is_a_bound_on_many_random_trajectories(allocation):
    """Property test (no hypothesis installed): 400 random fleets and layouts, random feasible
    controls and allocations, fading; plus AAVs that fly straight at users, the bound's own
    extreme.  No rollout may finish before the bound."""
    world = WorldConfig(num_users=3, area_size=3.0, kappa=0.3, rician_k=3.0, horizon=120)
    rng = np.random.default_rng(0)
    for case in range(40):
        M = int(rng.integers(1, 4))
        s = sample_scenarios(world, 10, seed=100 + case)
        q0 = (torch.rand(10, M, 2, generator=torch.Generator().manual_seed(case)) - 0.5) * 3.0
        noise = F.fleet_noise(world, 10, M, world.horizon, seed=case)
        g = torch.Generator().manual_seed(1000 + case)
        target = torch.randint(0, 3, (10, M), generator=g)

        def pol(obs, greedy=case % 2 == 0):
            q = obs[:, :2 * M].unflatten(-1, (M, 2))
            w = s.users[torch.arange(10)[:, None], target]
            direct = torch.atan2(w[..., 1] - q[..., 1], w[..., 0] - q[..., 0])
            heading = direct if greedy else torch.rand(10, M, generator=g) * 2 * math.pi
            speed = torch.full((10, M), 0.2) if greedy else torch.rand(10, M, generator=g) * 0.2
            a = {"heading": heading, "speed": speed}
            if allocation == "free":
                a["alloc"] = torch.softmax(3 * torch.randn(10, M * 3, generator=g), -1).unflatten(-1, (M, 3))
            return a
        roll, _ = F.closed_loop_rollout(pol, s, world, q0, noise=noise)
        T = completion_slots(roll.backlog, world)
        bound = F.lower_bound(s, world, q0, noise=noise, allocation=allocation)
        assert (T >= bound).all(), (case, M, T, bound)
    # ... and it is tight: for one user, both AAVs flying straight at it with the whole budget on
    # the nearer one (free) or split equally, the rollouts attain it, so a bound that claimed
    # one slot more would fail above
    world = world.replace(num_users=1)
    s = sample_scenarios(world, 50, seed=1)
    q0 = (torch.rand(50, 2, 2, generator=torch.Generator().manual_seed(0)) - 0.5) * 3.0
    noise = F.fleet_noise(world, 50, 2, world.horizon, seed=0)

    def straight(obs):
        q = obs[:, :4].unflatten(-1, (2, 2))
        w = s.users[:, :1]
        a = {"heading": torch.atan2(w[..., 1] - q[..., 1], w[..., 0] - q[..., 0]), "speed": torch.full((50, 2), 0.2)}
        if allocation == "free":
            a["alloc"] = torch.nn.functional.one_hot(torch.linalg.vector_norm(q - w, dim=-1).argmin(1), 2)[..., None].float()
        return a
    T = completion_slots(F.closed_loop_rollout(straight, s, world, q0, noise=noise)[0].backlog, world)
    bound = F.lower_bound(s, world, q0, noise=noise, allocation=allocation)
    assert (T >= bound).all() and int((T == bound).sum()) >= 25


def test_fleet_l4v_with_one_aav_is_l4v():
    world = WorldConfig(num_users=2, area_size=4.0, kappa=0.15, rician_k=6.0, horizon=60)
    s = sample_scenarios(world, 3, seed=0)
    kw = dict(seed=0, max_updates=3, train_noise="resample", eval_rollouts=2, learn_allocation=True)
    a = l4v.solve(s, world, **kw)
    b = l4v_fleet.solve(s, world, fleet=1, **kw)
    assert a.metrics.drop(columns=["train_seconds", "exec_seconds"]).equals(
        b.metrics[a.metrics.columns].drop(columns=["train_seconds", "exec_seconds"]))
    for k in a.trajectories:
        assert torch.equal(a.trajectories[k], b.trajectories[k]), k
    assert torch.equal(a.history["loss"], b.history["loss"])


def test_two_aavs_train_separate_and_report_fleet_metrics():
    world = WorldConfig(num_users=3, area_size=4.0, horizon=60)
    s = sample_scenarios(world, 2, seed=1)
    sol = l4v_fleet.solve(s, world, seed=0, fleet=2, max_updates=3, learn_allocation=True)
    m = sol.metrics
    assert sol.trajectories["positions"].shape == (2, 61, 2, 2)
    assert sol.trajectories["alloc"].shape == (2, 60, 2, 3)
    assert torch.allclose(sol.trajectories["alloc"].sum((-1, -2)), torch.ones(2, 60))   # one global budget
    lengths = F.path_lengths(sol.trajectories["positions"], torch.as_tensor(m.completion_slots.to_numpy().copy()))
    assert np.allclose(m.fleet_distance, lengths.sum(1).numpy()) and np.allclose(m.path_length, m.fleet_distance)
    assert (m.min_separation >= 0).all() and (m.max_step <= world.v_max + 1e-6).all()
    assert (m.completion_slots >= m.lower_bound).all()
    with pytest.raises(ValueError, match="aware"):
        l4v_fleet.solve(s, world, seed=0, aware=True, max_updates=1)
    with pytest.raises(ValueError, match="w_sep"):
        l4v_fleet.solve(s, world, seed=0, fleet=2, w_sep=-1.0, max_updates=1)
