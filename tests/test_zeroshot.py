"""The zero-shot policy: pretraining layouts and draws are disjoint from every test layout and
draw, the test is frozen (no gradient step), fine-tuning starts from the pretrained weights,
and a world with fewer users is fed through finished phantom users."""
import pytest
import torch

from paper_artifact.areas.fig_stress.experiments_structural import TEST20
from paper_artifact.methods import l4v, l4v_zeroshot as zs
from paper_artifact.world.model import WorldConfig, sample_channel_noise, sample_scenarios

WORLD = WorldConfig(num_users=2, area_size=4.0, kappa=0.15, rician_k=6.0, horizon=40)
TINY = dict(pretrain_layouts=4, train_slots=20, pretrain_users=2, pretrain_area=4.0)


def test_test_layouts_are_disjoint_from_the_1600_pretraining_layouts():
    world = WorldConfig(kappa=0.15, rician_k=6.0)           # the panel's: K = 4, L = 10
    pre = sample_scenarios(world, 1600, zs.PRETRAIN_SEED, stream="pretrain")
    test = sample_scenarios(world, TEST20["paper"], 0)
    a, b = pre.users.reshape(-1, 2).numpy(), test.users.reshape(-1, 2).numpy()
    shared = {tuple(x) for x in a} & {tuple(x) for x in b}
    assert not shared
    # the channel draws too: pretraining trains on (seed 1, "channel_train"), tests on (seed 0, "channel")
    pre_eps = sample_channel_noise(world, 20, 50, zs.PRETRAIN_SEED, stream="channel_train")
    test_eps = sample_channel_noise(world, 20, 50, 0, draw=0)
    firsts = lambda e: {tuple(x) for x in e[:, 0].reshape(len(e), -1).numpy()}   # noqa: E731  a draw's first slot
    assert not firsts(test_eps) & firsts(pre_eps)
    # the layout stream under the pretraining seed is not the pretraining stream either
    assert not torch.equal(sample_scenarios(world, 1, zs.PRETRAIN_SEED).users, pre.users[:1])


def test_pretraining_draws_only_from_the_pretrain_stream(monkeypatch):
    calls = []
    real = zs.sample_scenarios

    def spy(world, n, seed, **kw):
        calls.append((seed, kw.get("first"), kw.get("stream")))
        return real(world, n, seed, **kw)
    monkeypatch.setattr(zs, "sample_scenarios", spy)
    zs._PRETRAINED.clear()
    zs.pretrain(WORLD, zs.ZeroShotConfig(pretrain_layouts=4, pretrain_batch=2), l4v.L4VConfig(train_slots=10))
    assert calls == [(1, 0, "pretrain"), (1, 2, "pretrain")]   # 4 fresh layouts, 2 per update, seed 1


def test_zero_shot_test_is_frozen_and_paired():
    zs._PRETRAINED.clear()
    s = sample_scenarios(WORLD, 2, 0)
    sol = zs.solve(s, WORLD, seed=0, train_noise="resample", eval_rollouts=2, **TINY)
    m = sol.metrics
    assert len(m) == 4 and (m.updates == 0).all() and (m.train_seconds == 0).all()
    assert list(m.rollout) == [0, 1, 0, 1] and (m.pretrain_updates == 4).all()
    pre = next(iter(zs._PRETRAINED.values()))
    # no gradient step at test time: the policy executed is the pretrained one, bit for bit
    for k, v in sol.policy.mlp.state_dict().items():
        assert torch.equal(v, pre["state"][k])
    # the same layouts and draws again: the same rows (pretraining is reused, not redone)
    again = zs.solve(s, WORLD, seed=0, train_noise="resample", eval_rollouts=2, **TINY)
    cols = ["scenario", "rollout", "completion_slots", "lower_bound", "pretrain_seconds"]
    assert again.metrics[cols].equals(m[cols]) and len(zs._PRETRAINED) == 1
    assert sol.trajectories["positions"].shape == (2, 2, WORLD.horizon + 1, 2)
    with pytest.raises(ValueError, match="train_noise"):
        zs.solve(s, WORLD, seed=0, **TINY)
    with pytest.raises(ValueError, match="multiple"):
        zs.ZeroShotConfig(pretrain_layouts=10, pretrain_batch=3)


def test_fine_tuning_starts_from_the_pretrained_weights():
    zs._PRETRAINED.clear()
    s = sample_scenarios(WORLD, 2, 0)
    sol = zs.solve(s, WORLD, seed=0, train_noise="resample", eval_rollouts=1, finetune=2, lr=1e-12, **TINY)
    pre = next(iter(zs._PRETRAINED.values()))["state"]
    assert (sol.metrics.updates == 2).all() and (sol.metrics.finetune == 2).all()
    for k, v in sol.policy.mlp.state_dict().items():        # two steps of lr 1e-12: still the init
        assert torch.allclose(v, pre[k].expand_as(v), atol=1e-8)
    assert not torch.allclose(sol.policy.mlp.state_dict()["weights.0"],
                              l4v.solve(s, WORLD, seed=0, train_noise="resample", max_updates=1, lr=1e-12,
                                        learn_allocation=True, train_slots=20).policy.mlp.state_dict()["weights.0"])


def test_fewer_users_are_padded_with_finished_phantoms():
    zs._PRETRAINED.clear()
    big = WORLD.replace(num_users=3)
    pre = zs.pretrain(big, zs.ZeroShotConfig(pretrain_layouts=2, pretrain_users=3), l4v.L4VConfig(train_slots=10))
    small = zs.frozen_policy(pre["state"], WORLD, 3)
    same = zs.frozen_policy(pre["state"], big, 3)
    obs = torch.randn(5, 3 * 2 + 2)
    a = small(obs)
    assert a["alloc"].shape == (5, 2) and torch.allclose(a["alloc"].sum(-1), torch.ones(5))
    # the padded input is the 3-user observation with a third, finished user at user 1's place
    padded = torch.cat((obs[:, :6], obs[:, 2:4], obs[:, 6:], torch.zeros(5, 1)), 1)
    b = same(padded)
    assert torch.equal(a["heading"], b["heading"]) and torch.equal(a["speed"], b["speed"])
    assert torch.allclose(a["alloc"], b["alloc"][:, :2] / b["alloc"][:, :2].sum(-1, keepdim=True))
    with pytest.raises(ValueError, match="num_users=4"):
        zs.frozen_policy(pre["state"], WORLD.replace(num_users=4), 3)
