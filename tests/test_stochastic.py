"""The stochastic-channel protocol: training / planning draws and evaluation draws are
separate, a stochastic world without a draw is an error, and the lower bound stays a
bound when the method allocates the radio itself."""
import pytest
import torch

from paper_artifact.methods import l4v, mpc, sca, tsp
from paper_artifact.world.solution import mission_metrics
from paper_artifact.world.model import (Scenarios, WorldConfig, closed_loop_rollout, evaluation_draws, fading,
                                        rollout, sample_channel_noise, sample_scenarios)

FADING = WorldConfig(num_users=2, area_size=4.0, kappa=0.15, rician_k=6.0, horizon=120)


def test_stochastic_world_without_noise_is_an_error():
    s = sample_scenarios(FADING, 1, seed=0)
    with pytest.raises(ValueError, match="stochastic channel"):
        fading(None, FADING)
    with pytest.raises(ValueError, match="stochastic channel"):
        closed_loop_rollout(lambda o: {"speed": o[:, 0] * 0, "heading": o[:, 0] * 0}, s, FADING)
    with pytest.raises(ValueError, match="train_noise"):
        l4v.solve(s, FADING, seed=0, max_updates=1)
    assert fading(None, FADING.mean_channel()) is None          # the deterministic world is fine


def test_streams_are_separate_and_counter_based():
    ev = evaluation_draws(FADING, 3, 2, seed=0)
    assert ev.shape == (3, 2, FADING.horizon, 2, 3)
    # trial i's draws do not depend on the batch it is drawn in
    assert torch.equal(evaluation_draws(FADING, 1, 2, seed=0, first=2)[0], ev[2])
    train = sample_channel_noise(FADING, 3, FADING.horizon, 0, stream="channel_train", draw=0)
    assert not torch.equal(train, ev[:, 0]) and not torch.equal(ev[:, 0], ev[:, 1])
    with pytest.raises(ValueError, match="stream"):
        sample_channel_noise(FADING, 1, 5, 0, stream="layout")


def test_l4v_training_never_sees_the_evaluation_draw():
    s = sample_scenarios(FADING, 2, seed=0)
    a, b = evaluation_draws(FADING, 2, 1, seed=0), evaluation_draws(FADING, 2, 1, seed=7)
    kw = dict(seed=0, max_updates=4, learn_allocation=True)
    ra = l4v.solve(s, FADING, noise=a, train_noise="resample", **kw)
    rb = l4v.solve(s, FADING, noise=b, train_noise="resample", **kw)
    assert torch.equal(ra.history["loss"], rb.history["loss"])   # training is blind to eval draws
    fa = l4v.solve(s, FADING, noise=a, train_noise="fixed", **kw)
    fb = l4v.solve(s, FADING, noise=b, train_noise="fixed", **kw)
    assert not torch.equal(fa.history["loss"], fb.history["loss"])  # the clairvoyant arm is not


def test_l4v_rows_per_rollout_and_free_bound():
    s = sample_scenarios(FADING, 2, seed=0)
    sol = l4v.solve(s, FADING, seed=0, max_updates=2, train_noise="resample", eval_rollouts=3,
                    learn_allocation=True)
    m = sol.metrics
    assert m[["scenario", "rollout"]].values.tolist() == [[i, r] for i in range(2) for r in range(3)]
    assert sol.trajectories["positions"].shape == (2, 3, FADING.horizon + 1, 2)
    ev = evaluation_draws(FADING, 2, 3, seed=0)
    for r in range(3):
        m_r = mission_metrics(s, FADING, rollout(s, FADING, torch.zeros(2, 1), torch.zeros(2, 1),
                                                 noise=ev[:, r, :1]),
                              train_seconds=0, exec_seconds=0, updates=0, noise=ev[:, r],
                              allocation="free")
        assert (m[m.rollout == r].lower_bound.to_numpy() == m_r.lower_bound.to_numpy()).all()


def _planted():
    """Four users at the start, one with almost all the demand: hovering with the
    allocation in proportion to the backlog serves them all at N times the rate the
    equal split gives the big user, so the mission beats the equal-split bound."""
    w = WorldConfig(num_users=4, kappa=0.15, rician_k=6.0, horizon=60)
    s = Scenarios.from_arrays([[0.0, 0.0]] * 4, [4.0, 0.1, 0.1, 0.1])
    noise = sample_channel_noise(w, 1, w.horizon, seed=3)
    alloc = (s.demand / s.demand.sum())[:, None, :].expand(1, w.horizon, 4)
    roll = rollout(s, w, torch.zeros(1, w.horizon), torch.zeros(1, w.horizon), alloc=alloc, noise=noise)
    return s, w, roll, noise


def test_lower_bound_holds_with_learned_allocation():
    s, w, roll, noise = _planted()
    kw = dict(train_seconds=0, exec_seconds=0, updates=0, noise=noise)
    free = mission_metrics(s, w, roll, allocation="free", **kw)
    equal = mission_metrics(s, w, roll, **kw)
    assert free.success.all()
    assert (free.completion_slots >= free.lower_bound).all()
    assert (equal.lower_bound > equal.completion_slots).all()   # the equal-split bound is not one here


def test_heuristic_allocation_rule():
    w = WorldConfig(num_users=3)
    q = torch.zeros(1, 2)
    users = torch.tensor([[[0.5, 0.0], [3.0, 0.0], [1.0, 1.0]]])
    obs = torch.cat((q, (users - q[:, None]).flatten(1), torch.tensor([[1.0, 1.0, 0.0]])), 1)
    a = l4v.heuristic_allocation(obs, w)
    assert torch.allclose(a.sum(-1), torch.ones(1)) and a[0, 2] == 0 and a[0, 0] > a[0, 1] > 0
    done = obs.clone()
    done[:, -3:] = 0
    assert torch.allclose(l4v.heuristic_allocation(done, w), torch.full((1, 3), 1 / 3))
    with pytest.raises(ValueError, match="exclusive"):
        l4v.L4VConfig(learn_allocation=True, heuristic_allocation=True)


@pytest.mark.parametrize("method,budget", [(tsp, {}), (sca, {"max_iters": 2}), (mpc, {"inner_steps": 3})])
def test_planners_do_not_plan_on_the_evaluation_draw(method, budget):
    # Two evaluation draws that agree on the first slots and differ afterwards: a planner
    # that looked at the realised future would act differently already in those slots.
    w = FADING
    s = sample_scenarios(w, 2, seed=1)
    a = sample_channel_noise(w, 2, w.horizon, seed=1)
    b = sample_channel_noise(w, 2, w.horizon, seed=2)
    k = 8
    b[:, :k] = a[:, :k]
    pa = method.solve(s, w, seed=0, noise=a, **budget).trajectories["positions"]
    pb = method.solve(s, w, seed=0, noise=b, **budget).trajectories["positions"]
    assert torch.equal(pa[:, :k + 1], pb[:, :k + 1])
    if method is not sca:                 # closed loop: the draws do matter once they differ
        assert not torch.equal(pa, pb)
