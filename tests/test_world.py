"""The world model against numbers worked out by hand, its invariants and its errors."""
import math

import pytest
import torch

from paper_artifact.world import model
from paper_artifact.world.bounds import completion_lower_bound
from paper_artifact.world.energy import energy_per_slot, propulsion_power
from paper_artifact.world.model import (RowWorld, Scenarios, WorldConfig, closed_loop_rollout,
                                        completion_slots, fading, freeze_after_completion, observe, rollout,
                                        sample_channel_noise, sample_scenarios, service_rate, squared_norm, step)

torch.set_num_threads(1)
W = WorldConfig()


def one(users, demand=None, start=(0.0, 0.0), dtype=torch.float64):
    users = torch.tensor(users, dtype=dtype)
    demand = torch.full((len(users),), 3.0, dtype=dtype) if demand is None else torch.tensor(demand, dtype=dtype)
    return Scenarios.from_arrays(users, demand, start, dtype=dtype)


# -- hand-computed rates -------------------------------------------------------------

def test_rate_by_hand():
    w = WorldConfig(num_users=3)
    s = one([[1.0, 0.0], [0.1, 0.0], [0.0, -2.0]])
    r = service_rate(s.start, s.users, None, None, w)[0]
    # ln(1 + eta / (sigma2 * max(d^2, delta))) with eta=1, sigma2=0.1
    assert r[0].item() == pytest.approx(math.log(11.0))          # d^2 = 1
    assert r[1].item() == pytest.approx(math.log(101.0))         # d^2 = 0.01 -> clamped to 0.1
    assert r[2].item() == pytest.approx(math.log(1 + 1 / 0.4))   # d^2 = 4


def test_rate_path_loss_exponent_and_allocation():
    w = WorldConfig(num_users=2, nu=3.0)
    s = one([[2.0, 0.0], [0.0, 2.0]])
    r = service_rate(s.start, s.users, None, None, w)[0]
    assert r[0].item() == pytest.approx(math.log(1 + 1 / (0.1 * 8.0)))   # (d^2)^(3/2) = 8
    alloc = torch.tensor([[1.0, 0.0]], dtype=torch.float64)
    ra = service_rate(s.start, s.users, alloc, None, w)[0]
    assert ra[0].item() == pytest.approx(2 * r[0].item()) and ra[1].item() == 0.0
    half = torch.full((1, 2), 0.5, dtype=torch.float64)               # a_i = 1/N recovers equal split
    assert torch.allclose(service_rate(s.start, s.users, half, None, w), r[None])


def test_fading():
    assert fading(torch.randn(3, 4, 3), W) is None                    # deterministic channel: xi = 1
    eps = torch.tensor([[0.5, 1.0, -2.0]], dtype=torch.float64)
    w = WorldConfig(kappa=0.2, rician_k=3.0)
    los, s = math.sqrt(3 / 4), math.sqrt(1 / 8)
    expect = math.exp(0.2 * 0.5) * ((los + s * 1.0) ** 2 + (s * -2.0) ** 2)
    assert fading(eps, w).item() == pytest.approx(expect)
    assert fading(eps, WorldConfig(kappa=0.2)).item() == pytest.approx(math.exp(0.1))
    # Rician power is normalised: E|h|^2 = 1 for every K, so E[xi] = exp(kappa^2 / 2)
    big = torch.randn(400_000, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    for k in (0.0, 6.0):
        assert fading(big, WorldConfig(kappa=0.15, rician_k=k)).mean().item() == pytest.approx(
            math.exp(0.15 ** 2 / 2), rel=5e-3)


def test_step_serves_at_the_post_move_position():
    s = one([[1.0, 0.0]], [3.0])
    w = WorldConfig(num_users=1)
    q, d, r, rel = step(s.start, s.demand, s.users, torch.tensor([0.2], dtype=torch.float64),
                        torch.tensor([0.0], dtype=torch.float64), w)
    assert q[0].tolist() == pytest.approx([0.2, 0.0])
    rate = math.log(1 + 1 / (0.1 * 0.64))                             # served at q[t+1] = (0.2, 0)
    assert r.item() == pytest.approx(rate)
    assert d.item() == pytest.approx(3.0 - 0.1 * rate)
    assert rel[0, 0].tolist() == pytest.approx([0.8, 0.0])
    assert observe(q, rel, d)[0].tolist() == pytest.approx([0.2, 0.0, 0.8, 0.0, 3.0 - 0.1 * rate])


def test_backlog_is_clipped_at_zero_and_rollout_shapes():
    w = WorldConfig(num_users=2)
    s = one([[0.0, 0.0], [3.0, 0.0]], [0.01, 2.0])
    T = 7
    roll = rollout(s, w, torch.zeros(1, T, dtype=torch.float64), torch.zeros(1, T, dtype=torch.float64))
    assert roll.positions.shape == (1, T + 1, 2) and roll.backlog.shape == (1, T + 1, 2)
    assert roll.rates.shape == (1, T, 2)
    assert roll.backlog[0, 1, 0].item() == 0.0                        # 0.01 - 0.1 ln(101) < 0 -> 0
    assert (roll.backlog[:, 1:] <= roll.backlog[:, :-1]).all()         # backlog never grows


def test_completion_slots():
    w = WorldConfig(num_users=2, horizon=10)
    b = torch.zeros(3, 6, 2)
    b[:, 0] = 1.0
    b[0, 1:3] = 1.0                                                   # done at slot 3
    b[1, 1:] = 1.0                                                    # never done -> horizon
    b[2, 1:] = 0.0015                                                 # total 0.003 >= 0.002: not done
    b[2, 4:] = 0.0009                                                 # total 0.0018 < 0.002: done at 4
    assert completion_slots(b, w).tolist() == [3, 10, 4]


def test_an_open_loop_plan_frozen_after_completion_is_its_closed_loop_execution():
    """``freeze_after_completion`` (planners: GA, TSP, SCA) is the rule ``closed_loop_rollout``
    applies as it goes: a mission that has succeeded no longer moves, changes or is served."""
    w = WorldConfig(num_users=2, area_size=4.0, horizon=200)
    s = sample_scenarios(w, 3, seed=2, dtype=torch.float64)
    to_user = s.users[:, 0] - s.start
    heading = torch.atan2(to_user[:, 1], to_user[:, 0])[:, None].expand(3, w.horizon).contiguous()
    flown_so_far = w.v_max * torch.arange(w.horizon, dtype=torch.float64)
    speed = (to_user.norm(dim=-1, keepdim=True) - flown_so_far).clamp(0.0, w.v_max)  # to user 0, then hover
    speed[2], heading[2] = w.v_max, heading[2] + math.pi     # one flies away: never finishes
    roll, flown = freeze_after_completion(rollout(s, w, speed, heading), speed, w)
    slot = iter(range(w.horizon))
    replay = lambda obs: (lambda t: {"speed": speed[:, t], "heading": heading[:, t]})(next(slot))  # noqa: E731
    ref, acts = closed_loop_rollout(replay, s, w, stop_when_done=False)
    done = completion_slots(roll.backlog, w)
    assert (done[:2] < w.horizon).all() and done[2] == w.horizon        # both cases exercised
    for a, b in ((roll.positions, ref.positions), (roll.backlog, ref.backlog), (roll.rates, ref.rates),
                 (flown, acts["speed"])):
        assert torch.equal(a, b)


def _bits(x: torch.Tensor) -> torch.Tensor:
    return x.view(torch.int32 if x.dtype == torch.float32 else torch.int64)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_squared_norm_has_the_reduction_bits_on_both_sides_of_its_switch(dtype, monkeypatch):
    # the two-term sum against the reduction on the same inputs, bit for bit (signs of zero
    # included): zeros, huge/tiny pairs 40 orders of magnitude apart, infinities
    gen = torch.Generator().manual_seed(3)
    rel = torch.randn(3000, 4, 2, generator=gen, dtype=dtype) * torch.logspace(-20, 20, 8, dtype=dtype).repeat(375)[:, None, None]
    rel[0] = 0.0
    rel[1, :, 0] = 1e30
    rel[2, 0] = math.inf
    rel[3, 0] = -0.0
    reduced = (rel * rel).sum(-1)
    monkeypatch.setattr(model, "_TWO_TERM_SUM", 0)                 # every size adds the two squares
    assert torch.equal(_bits(squared_norm(rel)), _bits(reduced))
    assert torch.equal(_bits(squared_norm(rel[:10])), _bits(reduced[:10]))
    # with autograd it reduces, so the backward pass is the reduction's (a -0.0 gradient keeps its
    # sign there; through the two-term sum it would come back +0.0)
    a, b = rel.clone().requires_grad_(), rel.clone().requires_grad_()
    g = torch.randn(reduced.shape, generator=gen, dtype=dtype)
    g[:5] = -0.0
    (a * a).sum(-1).backward(g)
    squared_norm(b).backward(g)
    assert torch.equal(_bits(a.grad), _bits(b.grad))
    with torch.no_grad():
        assert torch.equal(_bits(squared_norm(rel.clone().requires_grad_())), _bits(reduced))


def test_row_world_rounds_as_each_rows_own_world():
    worlds = [WorldConfig(), WorldConfig(area_size=15.0, eta=2.0), WorldConfig(sigma2=0.25)]
    s = [sample_scenarios(w, 2, seed=1) for w in worlds]
    users = torch.cat([x.users for x in s])
    q = torch.cat([x.start for x in s]) + 0.3
    stacked = service_rate(q, users, None, None, RowWorld([w for w in worlds for _ in range(2)]))
    alone = torch.cat([service_rate(q[2 * i:2 * i + 2], x.users, None, None, w) for i, (x, w) in enumerate(zip(s, worlds))])
    assert torch.equal(stacked, alone)
    with pytest.raises(ValueError, match=r"must share WorldConfig\.v_max"):
        RowWorld([WorldConfig(), WorldConfig(v_max=0.3)])


# -- the certified lower bound -----------------------------------------------------------

def test_lower_bound_is_tight_for_one_user():
    # For a single user, flying straight at it at v_max and hovering is exactly the bound.
    w = WorldConfig(num_users=1)
    s = one([[3.0, 4.0]], [3.0])
    lb = completion_lower_bound(s, w).item()
    T = w.horizon
    heading = torch.full((1, T), math.atan2(4.0, 3.0), dtype=torch.float64)
    slots = torch.arange(T, dtype=torch.float64)
    speed = (5.0 - slots * w.v_max).clamp(min=0.0, max=w.v_max)[None]   # stop on the user
    roll = rollout(s, w, speed, heading)
    assert completion_slots(roll.backlog, w).item() == lb


def test_lower_bound_is_never_beaten_by_any_trajectory():
    torch.manual_seed(0)
    w = WorldConfig(num_users=3, area_size=4.0)
    s = sample_scenarios(w, 64, seed=3, dtype=torch.float64)
    lb = completion_lower_bound(s, w)
    T = w.horizon
    # random headings, greedy-to-user headings and full-speed zig-zags
    g = torch.Generator().manual_seed(1)
    speeds = [torch.rand(64, T, generator=g, dtype=torch.float64) * w.v_max,
              torch.full((64, T), w.v_max, dtype=torch.float64)]
    headings = [torch.rand(64, T, generator=g, dtype=torch.float64) * 2 * math.pi,
                torch.cumsum(torch.randn(64, T, generator=g, dtype=torch.float64) * 0.3, 1)]
    for sp in speeds:
        for hd in headings:
            T_done = completion_slots(rollout(s, w, sp, hd).backlog, w)
            assert (T_done >= lb).all()

    def greedy(obs):                                        # head for the largest backlog
        rel = obs[:, 2:2 + 2 * w.num_users].view(-1, w.num_users, 2)
        k = obs[:, 2 + 2 * w.num_users:].argmax(-1)
        target = rel[torch.arange(len(k)), k]
        return {"speed": torch.clamp(target.norm(dim=-1), max=w.v_max),
                "heading": torch.atan2(target[:, 1], target[:, 0])}
    roll, _ = closed_loop_rollout(greedy, s, w)
    T_done = completion_slots(roll.backlog, w)
    assert (T_done >= lb).all() and (T_done < w.horizon).all()


def test_lower_bound_with_fading_and_free_allocation():
    w = WorldConfig(num_users=2, kappa=0.15, rician_k=6.0, area_size=4.0)
    s = sample_scenarios(w, 16, seed=0, dtype=torch.float64)
    noise = sample_channel_noise(w, 16, w.horizon, seed=0, dtype=torch.float64)
    T = w.horizon
    g = torch.Generator().manual_seed(0)
    sp = torch.full((16, T), w.v_max, dtype=torch.float64)
    hd = torch.rand(16, T, generator=g, dtype=torch.float64) * 2 * math.pi
    alloc = torch.softmax(torch.randn(16, T, 2, generator=g, dtype=torch.float64) * 3, -1)
    T_eq = completion_slots(rollout(s, w, sp, hd, noise=noise).backlog, w)
    assert (T_eq >= completion_lower_bound(s, w, noise=noise)).all()
    T_free = completion_slots(rollout(s, w, sp, hd, alloc=alloc, noise=noise).backlog, w)
    assert (T_free >= completion_lower_bound(s, w, noise=noise, allocation="free")).all()
    with pytest.raises(ValueError, match="allocation"):
        completion_lower_bound(s, w, allocation="greedy")


# -- energy --------------------------------------------------------------------------

def test_propulsion_energy():
    assert propulsion_power(torch.tensor(0.0)).item() == pytest.approx(79.86 + 88.63)  # hover, ~168.5 W
    assert energy_per_slot(torch.tensor(0.0), W).item() == pytest.approx(16.849)
    v = torch.tensor(10.0, dtype=torch.float64)
    blade = 79.86 * (1 + 3 * 100 / 120 ** 2)
    induced = 88.63 * math.sqrt(math.sqrt(1 + 1e4 / (4 * 4.03 ** 4)) - 100 / (2 * 4.03 ** 2))
    parasite = 0.5 * 0.6 * 1.225 * 0.05 * 0.503 * 1000
    assert propulsion_power(v).item() == pytest.approx(blade + induced + parasite)
    x = torch.tensor([0.0, 0.1, 0.2], requires_grad=True)
    energy_per_slot(x, W).sum().backward()
    assert torch.isfinite(x.grad).all()                                   # differentiable at hover


# -- sampling and determinism -------------------------------------------------------------

def test_sampling_distribution_and_determinism():
    s = sample_scenarios(W, 200, seed=7)
    assert s.users.shape == (200, 4, 2) and s.demand.shape == (200, 4) and (s.start == 0).all()
    assert s.users.abs().max() <= 5.0 and s.demand.min() >= 2.0 and s.demand.max() < 4.0
    again = sample_scenarios(W, 200, seed=7)
    assert torch.equal(s.users, again.users) and torch.equal(s.demand, again.demand)
    # scenario i depends only on (seed, i): not on the batch size or on where the batch starts
    assert torch.equal(sample_scenarios(W, 3, seed=7).users, s.users[:3])
    assert torch.equal(sample_scenarios(W, 2, seed=7, first=5).demand, s.demand[5:7])
    assert not torch.equal(sample_scenarios(W, 3, seed=8).users, s.users[:3])
    n1 = sample_channel_noise(W, 4, 10, seed=1)
    assert torch.equal(n1[2:], sample_channel_noise(W, 2, 10, seed=1, first=2))


# -- bad input ------------------------------------------------------------------------

@pytest.mark.parametrize("field,value", [
    ("num_users", 0), ("area_size", -1.0), ("eta", 0.0), ("sigma2", float("nan")), ("tau", 0.0),
    ("v_max", -0.2), ("delta", 0.0), ("horizon", 0), ("kappa", -0.1), ("rician_k", -1.0),
    ("num_users", 2.5), ("area_size", "10"), ("nu", float("inf")),
])
def test_world_config_rejects_bad_values(field, value):
    with pytest.raises(ValueError, match=field):
        WorldConfig(**{field: value})


def test_world_config_replace():
    assert W.replace(num_users=8).num_users == 8
    with pytest.raises(ValueError, match="unknown WorldConfig field"):
        W.replace(users=3)


def test_scenarios_reject_bad_shapes():
    with pytest.raises(ValueError, match="users"):
        Scenarios(torch.zeros(2, 3), torch.zeros(2, 3), torch.zeros(2, 2))
    with pytest.raises(ValueError, match="demand"):
        Scenarios(torch.zeros(2, 3, 2), torch.zeros(2, 4), torch.zeros(2, 2))
    with pytest.raises(ValueError, match="start"):
        Scenarios(torch.zeros(2, 3, 2), torch.zeros(2, 3), torch.zeros(3, 2))
    with pytest.raises(ValueError, match="demand must be >= 0"):
        Scenarios(torch.zeros(1, 1, 2), -torch.ones(1, 1), torch.zeros(1, 2))
    with pytest.raises(ValueError, match="finite"):
        Scenarios(torch.full((1, 1, 2), float("nan")), torch.ones(1, 1), torch.zeros(1, 2))
    with pytest.raises(ValueError, match="num_users=4"):
        rollout(one([[1.0, 1.0]]), W, torch.zeros(1, 2), torch.zeros(1, 2))
    with pytest.raises(ValueError, match="n must be a positive integer"):
        sample_scenarios(W, 0, seed=0)
