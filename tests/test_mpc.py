"""Differentiable MPC: the window objective falls within a solve, per-scenario
independence, and the guarantees every method must show on easy scenarios."""
import pytest
import torch

from paper_artifact.methods import mpc
from paper_artifact.world.model import WorldConfig, sample_channel_noise, sample_scenarios

from .easy import EASY, EASY_SCENARIOS, assert_common_guarantees
from .rounding import BITWISE

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def easy_solution():
    return mpc.solve(EASY_SCENARIOS, EASY, seed=0)


def test_common_guarantees(easy_solution):
    m = easy_solution.metrics
    assert_common_guarantees(EASY_SCENARIOS, EASY, m)
    assert (m.train_seconds == 0).all() and (m.exec_seconds > 0).all()
    assert (m.updates == m.completion_slots).all()  # one solve per executed slot


def test_window_objective_decreases_within_a_solve(easy_solution):
    first, last = easy_solution.history["window_first"], easy_solution.history["window_last"]
    solved = ~torch.isnan(first)
    assert torch.equal(solved, ~torch.isnan(last))
    gain = torch.where(solved, first - last, torch.zeros_like(first))
    assert (gain.sum(1) / solved.sum(1) > 0).all()                    # on average, every scenario
    assert float((last[solved] < first[solved]).double().mean()) > 0.6  # and in most solves


def test_a_single_solve_from_the_start_lowers_the_window_cost():
    w = WorldConfig()
    s = sample_scenarios(w, 6, seed=2)
    ctrl = mpc.MPCController(s, w, mpc.MPCConfig())
    from paper_artifact.world.model import observe
    rel = s.users - s.start.unsqueeze(1)
    ctrl(observe(s.start, rel, s.demand))
    assert (ctrl.window_last[:, 0] < ctrl.window_first[:, 0]).all()


def test_same_result_and_independent_of_the_batch(easy_solution):
    again = mpc.solve(EASY_SCENARIOS, EASY, seed=0)
    assert torch.equal(again.trajectories["positions"], easy_solution.trajectories["positions"])
    alone = mpc.solve(EASY_SCENARIOS[2], EASY, seed=0, first=2)
    # on AVX2 the batch changes the rounding and MPC's closed loop amplifies it (tests/rounding.py):
    # measured up to 0.017 in position there, the same missions
    assert torch.allclose(alone.trajectories["positions"][0], easy_solution.trajectories["positions"][2],
                          atol=1e-5 if BITWISE else 0.05)
    assert alone.metrics.completion_slots[0] == easy_solution.metrics.completion_slots[2]


def test_finished_scenarios_are_frozen(easy_solution):
    m, pos = easy_solution.metrics, easy_solution.trajectories["positions"]
    for i, T in enumerate(m.completion_slots):
        assert torch.equal(pos[i, T:], pos[i, T].expand_as(pos[i, T:]))
        solved = ~torch.isnan(easy_solution.history["window_first"][i])
        assert solved[:T].all() and not solved[T:].any()  # no solve after completion


def test_budget_and_noise():
    with pytest.raises(ValueError, match="inner_steps"):
        mpc.solve(EASY_SCENARIOS, EASY, seed=0, steps=3)
    w = EASY.replace(rician_k=3.0, kappa=0.5)
    noise = sample_channel_noise(w, 2, w.horizon, seed=1)
    m = mpc.solve(EASY_SCENARIOS[:2], w, seed=0, noise=noise, inner_steps=5).metrics
    assert m.success.all() and (m.completion_slots >= m.lower_bound).all()
    assert (m.max_step <= w.v_max + 1e-6).all()
