"""SCA from the TSP start: the tangent bound, the monotone surrogate, never worse
than the start, and the guarantees every method must show on easy scenarios."""
import numpy as np
import pytest
import torch

from paper_artifact.methods import sca, tsp
from paper_artifact.world.model import (WorldConfig, fading, rollout, sample_channel_noise, sample_scenarios,
                                        service_rate)

from .easy import EASY, EASY_SCENARIOS, assert_common_guarantees

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def easy_solution():
    return sca.solve(EASY_SCENARIOS, EASY, seed=0, max_iters=10)


@pytest.mark.parametrize("nu", [2.0, 3.0])
def test_rate_lower_bound_is_global_and_tight(nu):
    w = WorldConfig(nu=nu)
    z = np.linspace(0.0, 30.0, 3001)
    c = w.eta / w.sigma2 * np.array([1.0, 0.3])[:, None]      # two fading levels
    g = np.log1p(c / np.maximum(z, w.delta) ** (nu / 2))
    g_delta = np.log1p(c / w.delta ** (nu / 2))
    for z0 in (0.0, 0.05, w.delta, 0.4, 2.0, 17.0):
        a, b = sca.rate_lower_bound(np.full_like(z, z0), c, w)
        lb = np.minimum(a - b * z, g_delta)
        assert (b >= 0).all() and (lb <= g + 1e-12).all()       # under-estimator everywhere
        at = np.abs(z - z0).argmin()
        assert lb[:, at] == pytest.approx(g[:, at], abs=1e-12)  # tight at the linearisation point


@pytest.mark.parametrize("world", [WorldConfig(), WorldConfig(nu=3.0, kappa=0.5, rician_k=4.0)])
def test_surrogate_world_is_the_world_model(world):
    """SCA's own float64 rate and backlog recursion (numpy, for the convex subproblems) are
    the world model's ``service_rate`` and ``rollout``, fading included."""
    T, N = 40, world.num_users
    s = sample_scenarios(world, 1, seed=4, dtype=torch.float64)
    gen = torch.Generator().manual_seed(0)
    heading = 2 * np.pi * torch.rand(1, T, generator=gen, dtype=torch.float64)
    speed = world.v_max * torch.rand(1, T, generator=gen, dtype=torch.float64)
    noise = sample_channel_noise(world, 1, T, seed=4, dtype=torch.float64)
    xi = fading(noise, world)
    roll = rollout(s, world, speed, heading, noise=noise if xi is not None else None)
    c = world.eta / world.sigma2 * (np.ones((T, N)) if xi is None else xi[0].numpy())
    q = roll.positions[0, 1:].numpy()
    z = ((q[:, None, :] - s.users[0].numpy()[None]) ** 2).sum(-1)
    rate = service_rate(roll.positions[0, 1:], s.users[0].expand(T, -1, -1), None,
                        None if xi is None else xi[0], world)
    np.testing.assert_allclose(sca._rate(z, c, world), rate.numpy(), rtol=1e-12)
    backlog = sca._backlog(q, s.users[0].numpy(), s.demand[0].numpy(), c, world)
    np.testing.assert_allclose(backlog, roll.backlog[0, 1:].numpy(), rtol=1e-12, atol=1e-12)
    assert (backlog[-1] < backlog[0]).all()                # something was served


def test_common_guarantees(easy_solution):
    s, m = EASY_SCENARIOS, easy_solution.metrics
    assert_common_guarantees(s, EASY, m)
    again = sca.solve(s, EASY, seed=0, max_iters=10)
    assert torch.equal(again.trajectories["positions"], easy_solution.trajectories["positions"])
    alone = sca.solve(s[3], EASY, seed=0, first=3, max_iters=10)
    assert alone.metrics.completion_slots[0] == m.completion_slots[3]


def test_surrogate_is_non_increasing_and_improves(easy_solution):
    J = easy_solution.history["surrogate"].numpy()
    for row in J:
        row = row[~np.isnan(row)]
        assert len(row) >= 2
        assert (np.diff(row) <= 1e-6 * row[0]).all()
        assert row[-1] < row[0]


def test_never_worse_than_the_tsp_start(easy_solution):
    m = easy_solution.metrics
    start = tsp.solve(EASY_SCENARIOS, EASY, seed=0).metrics
    assert (m.start_completion == start.completion_slots).all()
    assert (m.completion_slots <= start.completion_slots).all()
    assert (m.completion_slots < start.completion_slots).any()
    hist = easy_solution.history["completion"]
    assert (hist[:, 0].numpy() == start.completion_slots.to_numpy()).all()
    best = torch.tensor(m.best_iterate.tolist())
    assert (hist[torch.arange(4), best].numpy() == m.completion_slots.to_numpy()).all()


def test_default_scenarios_and_noise():
    w = WorldConfig()
    s = sample_scenarios(w, 2, seed=0)
    m = sca.solve(s, w, seed=0, max_iters=3).metrics
    assert m.success.all() and (m.completion_slots >= m.lower_bound).all()
    assert (m.completion_slots <= m.start_completion).all() and (m.max_step <= w.v_max + 1e-6).all()
    wn = EASY.replace(rician_k=3.0, kappa=0.5)
    noise = sample_channel_noise(wn, 2, wn.horizon, seed=1)
    # planned on the mean channel, scored on the draw: no success or improvement is
    # promised on it (start_completion is the TSP start's on the mean channel)
    m = sca.solve(EASY_SCENARIOS[:2], wn, seed=0, noise=noise, max_iters=3).metrics
    assert (m.completion_slots >= m.lower_bound).all()


def test_budget_errors():
    with pytest.raises(ValueError, match="max_iters"):
        sca.solve(EASY_SCENARIOS, EASY, seed=0, iterations=3)
    with pytest.raises(ValueError, match="not installed"):
        sca.solve(EASY_SCENARIOS, EASY, seed=0, solver="NO_SUCH_SOLVER")
