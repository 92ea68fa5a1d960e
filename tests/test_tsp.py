"""TSP planner: exact Held-Karp order, flight rule, and the common guarantees."""
import numpy as np
import pytest
import torch

from paper_artifact.methods import tsp
from paper_artifact.world.model import Scenarios, WorldConfig, sample_scenarios

from .easy import EASY, EASY_SCENARIOS, assert_common_guarantees

torch.set_num_threads(1)


@pytest.mark.parametrize("K", [1, 2, 3, 5, 7])
def test_held_karp_equals_brute_force(K):
    rng = np.random.default_rng(K)
    start, users = rng.normal(size=(25, 2)), rng.uniform(-5, 5, size=(25, K, 2))
    order, length = tsp.held_karp(start, users)
    order_bf, length_bf = tsp.brute_force_order(start, users)
    np.testing.assert_allclose(length, length_bf, rtol=1e-12)
    np.testing.assert_allclose(tsp.path_length(order, start, users), length, rtol=1e-12)
    assert (order == order_bf).all()  # continuous random instances: the optimum is unique
    assert (np.sort(order, 1) == np.arange(K)).all()


def test_held_karp_ten_users_is_a_permutation_no_longer_than_greedy():
    rng = np.random.default_rng(0)
    start, users = np.zeros((4, 2)), rng.uniform(-5, 5, size=(4, 10, 2))
    order, length = tsp.held_karp(start, users)
    assert (np.sort(order, 1) == np.arange(10)).all()
    # nearest-neighbour tour as an upper bound
    for b in range(4):
        left, pos, greedy = list(range(10)), start[b], []
        while left:
            j = min(left, key=lambda i: np.linalg.norm(users[b, i] - pos))
            greedy.append(j), left.remove(j)
            pos = users[b, j]
        assert length[b] <= tsp.path_length(np.array([greedy]), start[b:b + 1], users[b:b + 1])[0] + 1e-12


def test_easy_scenarios_common_guarantees():
    s = EASY_SCENARIOS
    sol = tsp.solve(s, EASY, seed=0)
    m = sol.metrics
    assert_common_guarantees(s, EASY, m)
    again = tsp.solve(s, EASY, seed=0)
    assert torch.equal(sol.trajectories["positions"], again.trajectories["positions"])
    alone = tsp.solve(s[2], EASY, seed=0, first=2)
    assert torch.equal(alone.trajectories["positions"][0], sol.trajectories["positions"][2])
    # frozen after completion
    T = int(m.completion_slots[0])
    pos = sol.trajectories["positions"][0]
    assert torch.equal(pos[T:], pos[T].expand_as(pos[T:]))


def test_completes_default_scenarios_and_respects_the_lower_bound():
    w = WorldConfig()
    s = sample_scenarios(w, 10, seed=0)
    m = tsp.solve(s, w, seed=0).metrics
    assert m.success.all()
    assert (m.completion_slots >= m.lower_bound).all()
    assert (m.max_step <= w.v_max + 1e-6).all()
    # flying the tour at v_max takes tour_length / v_max slots at most, plus the hovering
    assert (m.completion_slots < m.tour_length / w.v_max + 10 * w.num_users).all()


def test_flight_rule_on_a_hand_placed_instance():
    w = WorldConfig(num_users=2)
    # users on a line: the optimal open path visits (1,0) then (4,0)
    s = Scenarios.from_arrays([[4.0, 0.0], [1.0, 0.0]], [2.0, 2.0])
    sol = tsp.solve(s, w, seed=0)
    assert sol.policy.tolist() == [[1, 0]]
    pos = sol.trajectories["positions"][0]
    assert torch.allclose(pos[:, 1], torch.zeros_like(pos[:, 1]), atol=1e-6)  # straight line
    assert (pos[1:, 0] >= pos[:-1, 0] - 1e-6).all()                          # never turns back
    # hovering inside the clamp disk stops sqrt(delta) short of the user; the other rule flies onto it
    stop = 1.0 - w.delta ** 0.5 * (1 - 1e-3)
    assert int((pos[:, 0] - stop).abs().lt(1e-5).sum()) >= 2          # stops there and hovers
    assert float(pos[:, 0].max()) < 4.0                                # done before reaching (4,0)
    onto = tsp.solve(s, w, seed=0, hover_inside_clamp=False).trajectories["positions"][0]
    assert int((onto[:, 0] - 1.0).abs().lt(1e-5).sum()) >= 2


def test_user_served_en_route_is_skipped():
    w = WorldConfig(num_users=2)
    # the first user of the order has a tiny demand: it is served from afar and never visited
    s = Scenarios.from_arrays([[1.0, 0.0], [0.0, 3.0]], [0.01, 2.0])
    sol = tsp.solve(s, w, seed=0)
    assert sol.metrics.success[0]
    pos = sol.trajectories["positions"][0]
    assert float(pos[:, 0].max()) <= w.v_max + 1e-6  # served after one slot, then heads for the other


def test_unknown_budget_key_and_too_many_users():
    with pytest.raises(ValueError, match="hover_inside_clamp"):
        tsp.solve(sample_scenarios(EASY, 1, seed=0), EASY, seed=0, bogus=1)
    w = WorldConfig(num_users=3)
    with pytest.raises(ValueError, match="max_exact_users"):
        tsp.solve(sample_scenarios(w, 1, seed=0), w, seed=0, max_exact_users=2)


def test_noise_is_the_evaluation_draw():
    # planned on the mean channel, executed as the feedback rule on the draw (test_stochastic)
    w = WorldConfig(num_users=2, area_size=4.0, rician_k=3.0, kappa=0.5)
    s = sample_scenarios(w, 2, seed=3)
    from paper_artifact.world.model import sample_channel_noise
    noise = sample_channel_noise(w, 2, w.horizon, seed=3)
    m = tsp.solve(s, w, seed=0, noise=noise).metrics
    assert m.success.all() and (m.completion_slots >= m.lower_bound).all()
