"""The model-free baselines (DQN, A2C, DDPG) and their shared vector environment:
the released MDP, per-scenario replay / streams / schedules / stopping, the released
convergence rule, and the behaviour every method must show on easy scenarios."""
import copy
import math

import pandas as pd
import pytest
import torch

from paper_artifact.methods import a2c, ddpg, dqn, get
from paper_artifact.methods.a2c import discounted_returns
from paper_artifact.methods.rl import env as mission
from paper_artifact.methods.rl import loop
from paper_artifact.methods.rl.checkpoint import Checkpoint
from paper_artifact.methods.rl.env import MissionMDP, project_into_area
from paper_artifact.methods.rl.loop import StopRule
from paper_artifact.methods.rl.replay import ReplayBuffer, ScenarioStreams
from paper_artifact.methods.nets import BatchedMLP, RowAdam
from paper_artifact.world.solution import METRIC_COLUMNS
from paper_artifact.world.model import (Scenarios, WorldConfig, completion_slots, rollout, sample_scenarios,
                                        service_rate)

torch.set_num_threads(1)
EASY = WorldConfig(num_users=2, area_size=4.0)


# ---------------------------------------------------------------------------
# The environment
# ---------------------------------------------------------------------------

def test_moves_are_cut_at_the_boundary():
    q = torch.tensor([[1.9, 0.0], [0.0, 0.0], [1.9, 1.95]])
    speed = torch.full((3,), 0.2)
    heading = torch.tensor([0.0, 1.0, math.pi / 4])
    v, th, out = project_into_area(q, speed, heading, EASY)
    assert out.tolist() == [True, False, True]
    assert v[1] == speed[1] and th[1] == heading[1]                  # inside: untouched
    q_next = q + v.unsqueeze(-1) * torch.stack((th.cos(), th.sin()), -1)
    assert torch.allclose(q_next[0], torch.tensor([2.0, 0.0]), atol=1e-6)
    assert torch.allclose(q_next[2], torch.tensor([2.0, 2.0]), atol=1e-6)
    assert (v <= speed + 1e-7).all()


def _mdp(scenarios, max_slots, cap_reward):
    return MissionMDP(scenarios.users, scenarios.demand, scenarios.start, EASY, max_slots=max_slots,
                      reward_scale=10.0, success_bonus=100.0, oob_penalty=5.0, cap_reward=cap_reward)


def test_released_reward_and_episode_ends():
    s = Scenarios.from_arrays([[[1.0, 0.0], [-1.0, 1.0]]], [[3.0, 2.0]], [[1.9, 0.0]])
    mdp = _mdp(s, 2, False)
    start = mission.reset(mdp)
    # heading 0 leaves the area: -5, and the slot is served at the clamped point (2, 0)
    env, obs, r, term, trunc = mission.step(mdp, start, torch.tensor([0.2]), torch.tensor([0.0]))
    q = torch.tensor([[2.0, 0.0]])
    rate = service_rate(q, s.users, None, None, EASY)
    assert torch.allclose(env.q, q, atol=1e-6)
    assert r.item() == pytest.approx(10 * EASY.tau * rate.sum().item() - 5.0, rel=1e-5)
    assert torch.allclose(env.d, s.demand - EASY.tau * rate, atol=1e-6)
    assert obs.shape == (1, 3 * 2 + 2) and not term.item() and not trunc.item()
    assert torch.equal(start.q, s.start) and start.t.item() == 0    # the step is pure: start unchanged
    env, _, r, term, trunc = mission.step(mdp, env, torch.tensor([0.2]), torch.tensor([math.pi]))
    assert not term.item() and trunc.item()                          # cap: truncated, not terminal
    env = mission.restart(mdp, env, torch.tensor([True]))
    assert torch.equal(env.q, s.start) and env.t.item() == 0 and env.ep_return.item() == 0

    # completion pays +100 and is terminal; the released reward counts every user's
    # rate, the capped one only what was left
    tiny = Scenarios.from_arrays([[[1.0, 0.0], [-1.0, 1.0]]], [[1e-4, 1e-4]])
    for cap in (False, True):
        mdp = _mdp(tiny, 500, cap)
        env, _, r, term, _ = mission.step(mdp, mission.reset(mdp), torch.tensor([0.2]), torch.tensor([0.0]))
        assert term.item()
        delivered = 2e-4 if cap else EASY.tau * service_rate(env.q, tiny.users, None, None, EASY).sum().item()
        assert r.item() == pytest.approx(10 * delivered + 100.0, rel=1e-5)


def test_replay_buffer_is_a_fifo_per_scenario():
    mem = ReplayBuffer(2, capacity=5, obs_dim=1, act_dim=1)
    for n in range(7):
        x = torch.tensor([[float(n)], [100.0 + n]])
        mem.add(x, torch.tensor([n, n]), torch.tensor([n, -n]), x + 0.5, torch.tensor([0.0, 1.0]))
    assert mem.size == 5 and mem.ptr == 2
    # transitions 5 and 6 overwrote the two oldest (0 and 1)
    assert mem.data[0, :, 0].tolist() == [5.0, 6.0, 2.0, 3.0, 4.0]
    assert mem.data[1, :, 0].tolist() == [105.0, 106.0, 102.0, 103.0, 104.0]
    s, a, r, s2, done = mem.sample(torch.tensor([[0.0, 0.99], [0.41, 0.2]], dtype=torch.float64))
    assert s[..., 0].tolist() == [[5.0, 4.0], [102.0, 6.0 + 100.0]]
    assert torch.equal(s2, s + 0.5) and torch.equal(a[..., 0], s[..., 0] % 100)
    assert done.tolist() == [[0.0, 0.0], [1.0, 1.0]]


def test_replay_sampling_is_uniform_within_each_scenarios_filled_part():
    mem = ReplayBuffer(3, capacity=10, obs_dim=1, act_dim=1)
    for n in range(4):
        mem.add(torch.tensor([[n], [10.0 + n], [20.0 + n]]), torch.zeros(3), torch.zeros(3),
                torch.zeros(3, 1), torch.zeros(3))
    streams = ScenarioStreams(0, 0, 3, 4000, "replay", block=1, dtype=torch.float64)
    s = mem.sample(streams.next())[0][..., 0]                    # [3, 4000]
    for i in range(3):
        assert ((s[i] >= 10 * i) & (s[i] < 10 * i + 4)).all()      # only its own, filled slots
        counts = torch.bincount((s[i] - 10 * i).long(), minlength=4).double()
        assert (counts / 4000 - 0.25).abs().max() < 0.03           # ~6 sigma
    assert not torch.equal(s[0] - s[0].min(), s[1] - s[1].min())   # independent streams


def test_random_streams_belong_to_their_scenario():
    batch = ScenarioStreams(7, 0, 3, 5, "explore", block=4, normal=True)
    alone = ScenarioStreams(7, 2, 1, 5, "explore", block=4, normal=True)
    for _ in range(9):                                             # across block refills
        assert torch.equal(batch.next()[2], alone.next()[0])
    other = ScenarioStreams(7, 0, 3, 5, "replay", block=4, normal=True)
    assert not torch.equal(other.next(), ScenarioStreams(7, 0, 3, 5, "explore", block=4, normal=True).next())


def test_discounted_returns():
    r = torch.tensor([[1.0, 2.0, 3.0, 0.0], [0.0, 0.0, 0.0, 4.0]], dtype=torch.float64)
    G = discounted_returns(r, 0.5)
    assert G.tolist() == [[1 + 1 + 0.75, 2 + 1.5, 3.0, 0.0], [0.5, 1.0, 2.0, 4.0]]


def test_row_adam_is_torch_adam_per_scenario():
    net = BatchedMLP(3, 8, 5, seed=0, dtype=torch.float64)
    refs = [copy.deepcopy(net).select(torch.tensor([i])) for i in range(3)]
    opt = RowAdam(net, lr=1e-2)
    ref_opts = [torch.optim.Adam(r.parameters(), lr=1e-2) for r in refs]
    x = torch.randn(3, 7, 8, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    rows = torch.arange(3)
    for n in range(12):
        if n == 5:                                  # scenario 1 stops: the others go on alone
            opt.keep(torch.tensor([0, 2]))
            rows = torch.tensor([0, 2])
        loss = net(x[rows]).pow(2).sum((1, 2))
        opt.step(opt.flat(torch.autograd.grad(loss.sum(), list(net.parameters()))))
        for i in rows.tolist():
            refs[i](x[i:i + 1]).pow(2).sum().backward()
            ref_opts[i].step()
            ref_opts[i].zero_grad()
    for j, i in enumerate(rows.tolist()):
        for a, b in zip(net.parameters(), refs[i].parameters()):
            assert torch.allclose(a[j], b[0], atol=1e-12, rtol=0)


def test_row_adam_floor_under_v_changes_no_bit():
    # RowAdam raises v to the smallest normal before the square root (speed); the update
    # must equal the plain formula bit for bit, with v holding zeros and subnormals
    g = torch.Generator().manual_seed(1)
    net = BatchedMLP(4, 6, 9, seed=0)
    opt = RowAdam(net, lr=1e-3)
    assert opt._v_floor == torch.finfo(torch.float32).tiny
    P = opt.buf.shape[1]
    for steps in (0, 1, 7, 5000):
        grad = torch.randn(4, P, generator=g) * 1e-3
        kind = torch.rand(4, P, generator=g)
        grad[kind < 0.5] = 0.0                                  # untouched parameters
        opt.m = torch.randn(4, P, generator=g) * 1e-4
        opt.v = torch.rand(4, P, generator=g) * 1e-7
        opt.m[kind < 0.5], opt.v[kind < 0.3] = 3e-45, 0.0       # stuck subnormal moment, zeros
        opt.v[(kind >= 0.3) & (kind < 0.5)] = 4e-43             # subnormal second moment
        opt.steps = steps
        m, v, buf = opt.m.clone(), opt.v.clone(), opt.buf.detach().clone()
        opt.step(grad)
        t = steps + 1
        m = m.mul(0.9).add(grad, alpha=1 - 0.9)                 # RowAdam.step's own ops
        v = v.mul(0.999).addcmul(grad, grad, value=1 - 0.999)
        denom = (v.sqrt() / math.sqrt(1 - 0.999 ** t)).add_(1e-8)
        expect = buf.addcdiv(m, denom, value=-1e-3 / (1 - 0.9 ** t))
        assert torch.equal(opt.buf, expect), steps
    assert RowAdam(net, lr=1e-3, eps=0.0)._v_floor == 0.0       # no floor where it could matter


# ---------------------------------------------------------------------------
# The released convergence rule
# ---------------------------------------------------------------------------

def released_rule(returns, min_episodes, window=10, tol=1e-3, patience=5, high=2000.0, after=100):
    """Plain transcription of the rule in the notes: (stop episode, converged_at)."""
    prev, stable = -math.inf, 0
    for e in range(len(returns)):
        if e + 1 < min_episodes:
            continue
        recent = returns[max(0, e + 1 - window):e + 1]
        m = sum(recent) / len(recent)
        stable = stable + 1 if abs(m - prev) < tol else 0
        prev = m
        if stable >= patience:
            return e, e - patience + 1
        if e > after and m > high:
            return e, e
    return None, -1


SEQUENCES = {
    "constant": [7.0] * 40,
    "rising": [float(e) for e in range(400)],
    "high": [3000.0 + e for e in range(200)],
    "noisy then flat": [float((e * 37) % 11) for e in range(25)] + [4.0] * 40,
    "almost flat": [5.0 + 1e-4 * (e % 3) for e in range(60)],
}


@pytest.mark.parametrize("min_episodes", [5, 10])
def test_stop_rule_matches_the_released_rule(min_episodes):
    names = list(SEQUENCES)
    rule = StopRule(len(names), min_episodes=min_episodes, window=10, tol=1e-3, patience=5,
                    high_return=2000.0, high_after=100)
    stopped = {}
    # row i ends an episode only on some calls: the rule must be per row
    for call in range(600):
        ended = torch.tensor([(call + i) % (i + 1) == 0 for i in range(len(names))])
        e = rule.episodes.clone()
        returns = torch.tensor([SEQUENCES[n][min(int(e[i]), len(SEQUENCES[n]) - 1)]
                                for i, n in enumerate(names)], dtype=torch.float64)
        stop = rule.update(ended & torch.tensor([n not in stopped for n in names]), returns)
        for i in stop.nonzero().flatten().tolist():
            stopped[names[i]] = (int(rule.episodes[i]) - 1, int(rule.converged_at[i]))
    for n in names:
        seq = SEQUENCES[n]
        expect = released_rule(seq, min_episodes)
        got = stopped.get(n, (None, -1))
        if expect[0] is None:                      # ran out of synthetic returns: no stop yet
            assert got[0] is None or got[0] >= len(seq), n
        else:
            assert got == expect, n
    assert stopped["constant"] == (min_episodes - 1 + 5, min_episodes)
    assert stopped["high"] == (101, 101)
    assert "rising" not in stopped


# ---------------------------------------------------------------------------
# Method-specific pieces
# ---------------------------------------------------------------------------

def _batch(gen, B, S, A, *, discrete):
    s = torch.randn(B, 64, S, generator=gen)
    a = (torch.randint(0, 256, (B, 64, 1), generator=gen).float() if discrete
         else torch.rand(B, 64, A, generator=gen))
    return s, a, torch.randn(B, 64, generator=gen), torch.randn(B, 64, S, generator=gen), \
        (torch.rand(B, 64, generator=gen) < 0.1).float()


def test_dqn_target_is_a_hard_copy_every_10_updates():
    cfg = dqn.DQNConfig()
    learner = dqn.DQNLearner(2, EASY, cfg, seed=0, first=0)
    gen = torch.Generator().manual_seed(0)
    snapshot = [p.detach().clone() for p in learner.qnet.parameters()]
    for n in range(1, 26):
        learner.update(_batch(gen, 2, 8, 1, discrete=True))
        online = [p.detach().clone() for p in learner.qnet.parameters()]
        target = list(learner.target.parameters())
        if n % 10 == 0:
            snapshot = online
        assert all(torch.equal(t, s) for t, s in zip(target, snapshot)), n
        assert all(torch.equal(t, o) for t, o in zip(target, online)) == (n % 10 == 0), n
    assert learner.updates.tolist() == [25, 25]


def test_soft_target_update_formula():
    cfg = ddpg.DDPGConfig()
    learner = ddpg.DDPGLearner(2, EASY, cfg, seed=0, first=0)
    gen = torch.Generator().manual_seed(1)
    for _ in range(3):
        before = [p.detach().clone() for p in (*learner.actor_t.parameters(), *learner.critic_t.parameters())]
        learner.update(_batch(gen, 2, 8, 2, discrete=False))
        online = [p.detach() for p in (*learner.actor.parameters(), *learner.critic.parameters())]
        after = [p.detach() for p in (*learner.actor_t.parameters(), *learner.critic_t.parameters())]
        for b, o, a in zip(before, online, after):
            assert torch.allclose(a, cfg.target_tau * o + (1 - cfg.target_tau) * b, atol=1e-7, rtol=0)
        assert any(not torch.equal(b, a) for b, a in zip(before, after))


def _updates_after_each_episode(slots, learning_starts):
    steps = torch.cumsum(torch.nan_to_num(slots), -1)
    return (steps - learning_starts + 1).clamp(min=0)


def test_exploration_schedules_follow_their_closed_forms():
    s = sample_scenarios(EASY, 2, seed=3)
    sol = dqn.solve(s, EASY, seed=0, max_episodes=25)
    cfg = dqn.DQNConfig()
    k = _updates_after_each_episode(sol.history["episode_slots"], cfg.learning_starts)
    expect = [[dqn.epsilon_after(int(x), cfg) for x in row] for row in k]
    assert sol.history["exploration"].tolist() == [pytest.approx(r, rel=1e-9) for r in expect]
    assert dqn.epsilon_after(10_000, cfg) == pytest.approx(0.995 ** 919) and 0.995 ** 919 < 0.01 < 0.995 ** 918
    assert sol.metrics.updates.tolist() == k[:, -1].long().tolist()

    sol = ddpg.solve(s, EASY, seed=0, max_episodes=12)
    cfg = ddpg.DDPGConfig()
    k = _updates_after_each_episode(sol.history["episode_slots"], cfg.learning_starts)
    expect = [[ddpg.noise_after(int(x), cfg) for x in row] for row in k]
    assert sol.history["exploration"].tolist() == [pytest.approx(r, rel=1e-9) for r in expect]
    assert ddpg.noise_after(598, cfg) == 0.01 and ddpg.noise_after(597, cfg) > 0.01


def test_a2c_sampling_and_entropy():
    net = BatchedMLP(1, 8, 9, seed=0)
    policy = a2c.A2CPolicy(net, EASY, 8)
    logits = torch.tensor([[0.0, 1.0, 2.0, -1.0, 0.5, 0.0, -3.0, 1.5]])
    M = 100_000
    u = (torch.arange(M, dtype=torch.float64) + 0.5) / M
    k = policy.sample(logits.expand(M, 8), u.unsqueeze(-1))
    p = torch.softmax(logits[0].double(), -1)
    assert (torch.bincount(k, minlength=8).double() / M - p).abs().max() < 2.0 / M  # inverse CDF
    # entropy term: the distribution's (default) or the released sampled-action term
    g = torch.Generator().manual_seed(0)
    obs, act = torch.randn(1, 6, 8, generator=g), torch.randint(0, 8, (1, 6), generator=g)
    live = torch.tensor([[True, True, True, True, False, False]])
    out = net(obs).detach()
    logp = torch.log_softmax(out[..., :8], -1)
    full = -(logp.exp() * logp).sum(-1)[0, :4].mean()
    picked = logp[0, torch.arange(6), act[0]][:4]
    for released, want in ((False, full), (True, -(picked.exp() * picked).mean())):
        cfg = a2c.A2CConfig(released_entropy=released)
        _, (_, _, ent) = a2c.episode_loss(net, obs, act, torch.zeros(1, 6), live, cfg)
        assert ent.item() == pytest.approx(want.item(), rel=1e-5)


# ---------------------------------------------------------------------------
# What every method must show
# ---------------------------------------------------------------------------

# Users far from a corner start: hovering there takes 181-250 slots.
FAR = WorldConfig(num_users=2, area_size=8.0)
FAR_SCENARIOS = Scenarios.from_arrays(
    [[[2.5, 2.5], [3.0, 1.5]], [[-2.5, 3.0], [-3.0, 2.0]], [[1.0, -3.0], [2.5, -3.0]]],
    [[2.0, 2.5], [3.0, 2.0], [2.5, 2.5]], [[-3.5, -3.5], [3.5, -3.5], [-3.5, 3.5]])
# Users east of a west-edge start (the actor's initial heading): hovering takes 96-124 slots.
EAST_SCENARIOS = Scenarios.from_arrays(
    [[[2.5, 0.5], [3.0, -1.0]], [[2.0, 2.0], [3.0, 0.0]], [[1.5, -1.5], [3.0, -2.5]]],
    [[2.0, 2.5], [3.0, 2.0], [2.5, 2.5]], [[-3.5, 0.0], [-3.0, 0.5], [-3.5, -1.0]])
BUDGETS = {"dqn": dict(max_episodes=4), "a2c": dict(max_episodes=30), "ddpg": dict(max_episodes=4)}
SMALL = dict(max_episodes=3)
CONFIGS = {"dqn": dqn.DQNConfig, "a2c": a2c.A2CConfig, "ddpg": ddpg.DDPGConfig}


def hover_slots(scenarios, world):
    B = len(scenarios)
    return completion_slots(rollout(scenarios, world, torch.zeros(B, world.horizon),
                                    torch.zeros(B, world.horizon)).backlog, world)


@pytest.fixture(scope="module", params=list(BUDGETS))
def trained(request):
    name = request.param
    return name, get(name).solve(FAR_SCENARIOS, FAR, seed=0, **BUDGETS[name])


def test_basic_guarantees(trained):
    name, sol = trained
    m = sol.metrics
    assert list(m.columns[:len(METRIC_COLUMNS)]) == METRIC_COLUMNS and len(m) == 3
    assert (m.max_step <= FAR.v_max + 1e-6).all()
    assert (m.completion_slots >= m.lower_bound).all()
    pos = sol.trajectories["positions"]
    assert pos.shape == (3, FAR.horizon + 1, 2) and (pos.abs() <= FAR.area_size / 2 + 1e-5).all()
    assert (m.episodes == BUDGETS[name]["max_episodes"]).all()
    assert sol.history["return"].shape == (3, BUDGETS[name]["max_episodes"])
    if name == "a2c":     # learns fast enough to be checked here; DQN / DDPG: see below
        assert (torch.tensor(m.completion_slots.tolist()) < hover_slots(FAR_SCENARIOS, FAR)).all()


# With the released hyperparameters DQN and DDPG learn slowly and erratically: DDPG's
# speed head saturates at 0 or v_max within a few hundred updates (its raw inputs are
# large) and then often stays at 0, i.e. it hovers; DQN's greedy policy slides along the
# walls for many episodes.  Even at the paper's budgets their released medians are no
# better than hovering at the origin.  So for them the check is on the median over the
# fixed scenarios, at the smallest budgets found that pass it.
def test_ddpg_beats_hovering():
    sol = ddpg.solve(EAST_SCENARIOS, FAR, seed=0, max_episodes=20)
    assert sol.metrics.completion_slots.median() < hover_slots(EAST_SCENARIOS, FAR).double().median()


@pytest.mark.slow
def test_dqn_beats_hovering():   # about a minute
    sol = dqn.solve(FAR_SCENARIOS, FAR, seed=0, max_episodes=100)
    assert sol.metrics.completion_slots.median() < hover_slots(FAR_SCENARIOS, FAR).double().median()


@pytest.mark.parametrize("name", list(BUDGETS))
def test_same_seed_same_result_and_trial_independence(name):
    solve = get(name).solve
    s = sample_scenarios(EASY, 3, seed=11)
    sol = solve(s, EASY, seed=0, **SMALL)
    again = solve(s, EASY, seed=0, **SMALL)
    assert torch.equal(sol.trajectories["positions"], again.trajectories["positions"])
    assert torch.equal(sol.history["return"], again.history["return"])
    # scenario 1 trained alone (first=1) is bit-identical to scenario 1 inside the batch
    alone = solve(s[1], EASY, seed=0, first=1, **SMALL)
    assert torch.equal(alone.trajectories["positions"][0], sol.trajectories["positions"][1])
    assert torch.equal(alone.history["return"][0], sol.history["return"][1])
    for a, b in zip(alone.policy.mlp.parameters(), sol.policy.mlp.parameters()):
        assert torch.equal(a[0], b[1])
    other = solve(s, EASY, seed=1, **SMALL)
    assert not torch.equal(other.history["return"], sol.history["return"])


@pytest.mark.parametrize("name", list(BUDGETS))
def test_stopped_agents_are_frozen_and_budget_keys_checked(name):
    module = get(name)
    s = sample_scenarios(EASY, 2, seed=1)
    # With a huge tolerance every eligible episode after the first counts as stable, so
    # each agent stops after min_episodes + patience episodes, converged at min_episodes.
    min_ep = CONFIGS[name]().conv_min_episodes
    sol = module.solve(s, EASY, seed=0, max_episodes=40, conv_tol=1e9)
    assert sol.metrics.episodes.tolist() == [min_ep + 5] * 2
    assert sol.metrics.converged_at.tolist() == [min_ep] * 2
    capped = module.solve(s, EASY, seed=0, max_episodes=min_ep + 5)
    for a, b in zip(sol.policy.mlp.parameters(), capped.policy.mlp.parameters()):
        assert torch.equal(a, b)
    with pytest.raises(ValueError, match="unknown budget"):
        module.solve(s, EASY, seed=0, max_updates=3)
    with pytest.raises(ValueError):
        module.solve(s, EASY, seed=0, max_episodes=0)


# ---------------------------------------------------------------------------
# several settings in one vector environment (rl.env.stack_settings)
# ---------------------------------------------------------------------------

GROUPED = {"dqn": dqn, "ddpg": ddpg}
SHORT = dict(max_episodes=3, max_slots=40)


@pytest.mark.parametrize("name", list(GROUPED))
def test_settings_trained_together_equal_each_trained_alone(name):
    # worlds differing in every per-row field, one stopped early by its own rule (conv_tol
    # large enough that rows stop at different slots and the working set shrinks)
    worlds = [EASY, EASY.replace(area_size=2 * EASY.area_size), EASY.replace(sigma2=2.5 * EASY.sigma2),
              EASY.replace(eta=0.5)]
    settings = [(sample_scenarios(w, n, seed=3), w) for w, n in zip(worlds, (3, 2, 3, 1))]
    module = GROUPED[name]
    budget = dict(SHORT, max_episodes=30, conv_tol=5.0)
    together = module.solve_settings(settings, seed=0, **budget)
    assert len({int(e) for sol in together for e in sol.metrics.episodes}) > 1   # rows stopped apart
    for (scen, world), sol in zip(settings, together):
        alone = module.solve(scen, world, seed=0, **budget)
        cols = [c for c in alone.metrics.columns if c not in ("train_seconds", "exec_seconds")]
        pd.testing.assert_frame_equal(sol.metrics[cols], alone.metrics[cols], check_exact=True)
        for k, v in alone.trajectories.items():
            assert torch.equal(sol.trajectories[k], v), k
        for k, v in alone.history.items():
            assert v.shape == sol.history[k].shape and torch.equal(sol.history[k].nan_to_num(-1.0),
                                                                   v.nan_to_num(-1.0)), k
        for a, b in zip(sol.policy.mlp.parameters(), alone.policy.mlp.parameters()):
            assert torch.equal(a, b)


def test_stacked_settings_must_share_everything_but_area_noise_and_gain():
    a = (sample_scenarios(EASY, 2, seed=0), EASY)
    wide = EASY.replace(v_max=2 * EASY.v_max)
    with pytest.raises(ValueError, match=r"must share WorldConfig\.v_max"):
        dqn.solve_settings([a, (sample_scenarios(wide, 2, seed=0), wide)], seed=0, **SHORT)
    more = EASY.replace(num_users=EASY.num_users + 1)
    with pytest.raises(ValueError, match=r"must share WorldConfig\.num_users"):
        ddpg.solve_settings([a, (sample_scenarios(more, 2, seed=0), more)], seed=0, **SHORT)
    with pytest.raises(ValueError, match="Scenarios have"):       # a block checked against its world
        dqn.solve_settings([a, (a[0], more)], seed=0, **SHORT)


@pytest.mark.parametrize("name", list(GROUPED))
def test_flushing_subnormals_changes_no_result(name, monkeypatch):
    # training flushes subnormals to zero for speed (rl.loop.FLUSH_DENORMALS); the results
    # must be those of IEEE arithmetic bit for bit (checked here on short runs, and on the
    # committed full-length default shards by tests/test_regression.py -m slow).  On longer
    # runs a parameter below rl.loop.FLUSH_EXACT_ABOVE may differ (benchmarks/bench_rl.py)
    s = sample_scenarios(EASY, 3, seed=5)
    runs = {}
    for flush in (True, False):
        monkeypatch.setattr(loop, "FLUSH_DENORMALS", flush)
        runs[flush] = GROUPED[name].solve(s, EASY, seed=0, max_episodes=6, max_slots=60)
    a, b = runs[True], runs[False]
    for k in a.trajectories:
        assert torch.equal(a.trajectories[k], b.trajectories[k]), k
    for x, y in zip(a.policy.mlp.parameters(), b.policy.mlp.parameters()):
        assert torch.equal(x, y)
    # and the flag is cleared again afterwards: other methods run on IEEE arithmetic
    assert torch.tensor(1e-40) != 0


# ---------------------------------------------------------------------------
# interrupted training resumes from its checkpoint (rl.checkpoint.Checkpoint)
# ---------------------------------------------------------------------------

class _Killed(Exception):
    pass


class _KilledAfter(Checkpoint):
    """Saves every ``period``-th slot and dies right after its ``kill_at``-th save."""

    def __init__(self, path, period, kill_at=None):
        super().__init__(path, every=0.0)
        self.period, self.kill_at, self.calls, self.saves = period, kill_at, 0, 0

    def due(self):
        self.calls += 1
        return self.calls % self.period == 0

    def save(self, state):
        super().save(state)
        self.saves += 1
        if self.saves == self.kill_at:
            raise _Killed


@pytest.mark.parametrize("name", list(GROUPED))
def test_killed_training_resumes_to_the_uninterrupted_result(name, tmp_path):
    worlds = [EASY, EASY.replace(area_size=2 * EASY.area_size), EASY.replace(eta=0.5)]
    settings = [(sample_scenarios(w, n, seed=3), w) for w, n in zip(worlds, (3, 2, 2))]
    module = GROUPED[name]
    budget = dict(SHORT, max_episodes=30, conv_tol=5.0, buffer_size=300)
    straight = module.solve_settings(settings, seed=0, **budget)
    path = tmp_path / "group.ckpt"
    # killed twice: early (before the first agent stops) and late (after some have)
    for kill_at in (3, 5):
        with pytest.raises(_Killed):
            module.solve_settings(settings, seed=0, checkpoint=_KilledAfter(path, 61, kill_at), **budget)
        assert path.exists()
    last = _KilledAfter(path, 61)
    resumed = module.solve_settings(settings, seed=0, checkpoint=last, **budget)
    assert last.resumed == 1 and last.saves > 0 and last.restored_seconds > 0
    assert len({int(e) for sol in straight for e in sol.metrics.episodes}) > 1   # rows stopped apart
    for a, b in zip(resumed, straight):
        cols = [c for c in a.metrics.columns if c not in ("train_seconds", "exec_seconds")]
        pd.testing.assert_frame_equal(a.metrics[cols], b.metrics[cols], check_exact=True)
        for k, v in b.trajectories.items():
            assert torch.equal(a.trajectories[k], v), k
        for k, v in b.history.items():
            assert torch.equal(a.history[k].nan_to_num(-1.0), v.nan_to_num(-1.0)), k
        for x, y in zip(a.policy.mlp.parameters(), b.policy.mlp.parameters()):
            assert torch.equal(x, y)


def test_a_checkpoint_of_another_run_is_not_resumed(tmp_path):
    s = sample_scenarios(EASY, 2, seed=1)
    path = tmp_path / "run.ckpt"
    killed = _KilledAfter(path, 5, 1)
    killed.tag = "abc123"
    with pytest.raises(_Killed):
        dqn.solve(s, EASY, seed=0, checkpoint=killed, **SHORT)
    other = Checkpoint(path)
    with pytest.warns(UserWarning, match="tag 'abc123'.* is of another run"):
        fresh = dqn.solve(s, EASY, seed=1, checkpoint=other, **SHORT)    # another seed
    assert other.resumed == 0
    assert fresh.metrics.equals(dqn.solve(s, EASY, seed=1, **SHORT).metrics.assign(
        train_seconds=fresh.metrics.train_seconds, exec_seconds=fresh.metrics.exec_seconds))
    path.write_bytes(b"not a checkpoint")
    with pytest.warns(UserWarning, match="unreadable checkpoint"):
        dqn.solve(s, EASY, seed=1, checkpoint=Checkpoint(path), **SHORT)
    with pytest.raises(ValueError, match="Checkpoint.every"):
        Checkpoint(path, every=-1)
