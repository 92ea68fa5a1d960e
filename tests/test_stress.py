"""Fig. 6 (a, b, f): observation faults touch the policy input only, a mismatched channel is
used only at deployment, frozen deployment reproduces the training shard's own evaluation,
and the stress measures on planted tables."""
import dataclasses
import functools
import math

import numpy as np
import pandas as pd
import pytest
import torch

from paper_artifact.claims import registry as claims
from paper_artifact.world import deploy, faults
from paper_artifact.runs import experiments as ex
from paper_artifact.areas.fig_stress import experiments_stress as es, stress
from paper_artifact.runs import deployment
from paper_artifact import methods
from paper_artifact.methods import l4v
from paper_artifact.world.model import (WorldConfig, closed_loop_rollout, evaluation_draws, fading, observe,
                                        rollout, sample_scenarios)

torch.set_num_threads(1)
NOMINAL = WorldConfig(kappa=0.15, rician_k=6.0, horizon=80)


class Recorder:
    """A policy that flies a fixed control sequence and records what it was shown."""

    def __init__(self, B, T, seed=0):
        g = torch.Generator().manual_seed(seed)
        self.speed = 0.2 * torch.rand(B, T, generator=g)
        self.heading = math.pi * (2 * torch.rand(B, T, generator=g) - 1)
        self.seen, self.t = [], 0

    def __call__(self, obs):
        self.seen.append(obs.clone())
        a = {"speed": self.speed[:, self.t], "heading": self.heading[:, self.t]}
        self.t += 1
        return a


def _faults(world, B, kinds=("user_bias", "mask", "aav_bias")):
    return faults.draw(kinds, world, 0, list(range(B)), 0)


def test_faults_act_on_the_policy_input_only():
    """With controls that ignore the observation, masking and both biases leave the true
    positions and backlog bit for bit unchanged; the policy is shown exactly the faulty
    observation; and replaying the executed controls open loop gives the same true state."""
    world, B = NOMINAL, 3
    sc = sample_scenarios(world, B, 0)
    eps = evaluation_draws(world, B, 1, 0)[:, 0]
    clean, rec = Recorder(B, world.horizon), Recorder(B, world.horizon)
    roll0, _ = closed_loop_rollout(clean, sc, world, noise=eps, stop_when_done=False)
    f = _faults(world, B)
    roll1, acts = closed_loop_rollout(rec, sc, world, noise=eps, observe_fn=f, stop_when_done=False)
    assert torch.equal(roll0.positions, roll1.positions) and torch.equal(roll0.backlog, roll1.backlog)
    N = world.num_users
    for t in (0, 1, 17, 60):
        q, d = roll1.positions[:, t], roll1.backlog[:, t]
        seen = rec.seen[t]
        assert torch.allclose(seen[:, :2], q + f.aav_bias)                              # q_hat = q + b
        rel_seen = seen[:, 2:2 + 2 * N].unflatten(-1, (N, 2))
        assert torch.allclose(rel_seen, sc.users + f.user_bias - (q + f.aav_bias)[:, None], atol=1e-6)
        if t == 0:
            assert torch.equal(seen[:, -N:], sc.demand)                                 # d_hat[0] = D
        else:
            kept = f.mask[:, t]
            assert torch.equal(seen[:, -N:][kept], rec.seen[t - 1][:, -N:][kept])       # the stale value
            assert torch.equal(seen[:, -N:][~kept], d[~kept])                           # the true backlog
    assert f.mask.float().mean().item() == pytest.approx(0.5, abs=0.05)
    # the world moved on the executed controls from the true state, not from what was seen
    replay = rollout(sc, world, acts["speed"], acts["heading"], noise=eps)
    assert torch.allclose(replay.positions, roll1.positions) and torch.allclose(replay.backlog, roll1.backlog)


def test_no_observe_fn_is_bit_identical_to_the_true_observation():
    world, B = NOMINAL, 4
    sc = sample_scenarios(world, B, 0)
    eps = evaluation_draws(world, B, 1, 0)[:, 0]
    from paper_artifact.methods.nets import BatchedMLP
    policy = l4v.L4VPolicy(BatchedMLP(B, 3 * 4 + 2, 6, seed=0), world, learn_allocation=True)
    with torch.no_grad():
        a, acts_a = closed_loop_rollout(policy, sc, world, noise=eps)
        b, acts_b = closed_loop_rollout(policy, sc, world, noise=eps, observe_fn=lambda t, q, rel, d, prev:
                                        observe(q, rel, d))
        c, _ = closed_loop_rollout(policy, sc, world, noise=eps, observe_fn=faults.ObservationFaults())
    for x, y in ((a, b), (a, c)):
        assert all(torch.equal(u, v) for u, v in zip(x, y))
    assert all(torch.equal(acts_a[k], acts_b[k]) for k in acts_a)
    # a real fault does change the policy's path (the check above can fail)
    d, _ = closed_loop_rollout(policy, sc, world, noise=eps, observe_fn=_faults(world, B, ("user_bias",)))
    assert not torch.equal(a.positions, d.positions)


def test_faults_are_paired_across_conditions_and_rollouts():
    w = NOMINAL
    alone, both = faults.draw(["user_bias"], w, 0, [3, 4], 2), faults.draw(["mask", "user_bias"], w, 0, [3, 4], 2)
    mask = faults.draw(["mask"], w, 0, [3, 4], 2)
    assert torch.equal(alone.user_bias, both.user_bias) and torch.equal(mask.mask, both.mask)
    assert torch.equal(faults.draw(["user_bias"], w, 0, [4], 2).user_bias[0], alone.user_bias[1])  # per trial
    assert not torch.equal(faults.draw(["user_bias"], w, 0, [3, 4], 3).user_bias, alone.user_bias)
    assert faults.draw([], w, 0, [0], 0) is None
    assert float(alone.user_bias.std()) == pytest.approx(0.30, rel=0.6)
    with pytest.raises(ValueError, match="unknown fault kind.*'gps'"):
        faults.draw(["gps"], w, 0, [0], 0)
    with pytest.raises(ValueError, match="mask_prob out of range, got 1.5"):
        faults.draw(["mask"], w, 0, [0], 0, mask_prob=1.5)
    with pytest.raises(ValueError, match="may change only kappa, rician_k, nu.*'eta'"):
        deploy.check_condition({"world": {"eta": 2.0}})
    with pytest.raises(ValueError, match="unknown condition key.*'fault'"):
        deploy.check_condition({"fault": ["mask"]})


def test_turn_variation_readings():
    h = torch.tensor([[0.1] * 7, [0.0, 0.3, 0.0, 0.3, 0.0, 0.3, 0.0], [0.0, 0.2, 0.4, 0.6, 9.0, 9.0, 9.0]])
    tv, res = deploy.turn_variation(h, torch.tensor([7, 7, 4]))
    assert tv[0] == 0 and res[0] == 0                                 # no turn
    assert tv[1].item() == pytest.approx(1 - math.cos(0.3))           # every slot turns by 0.3
    assert res[1].item() == pytest.approx(1 - math.cos(0.3))          # +-0.3 alternating: |mean e^i| = cos 0.3
    assert tv[2].item() == pytest.approx(1 - math.cos(0.2))           # slots after completion do not count
    assert res[2].item() == pytest.approx(0.0, abs=1e-12)             # a steady turn is no variation here
    assert deploy.turn_variation(h[:1], torch.tensor([1]))[0].item() == 0     # one slot: no turn


def test_stress_experiments_share_the_nominal_set_and_name_their_training():
    prof = "paper"
    nominal = ex.shards(ex.get_experiment("stress_train"), prof)
    fig4 = [s for s in ex.shards(ex.get_experiment("alloc_paired"), prof) if s.arm == "learned" and s.value == 4]
    assert [s.key for s in nominal] == [s.key for s in fig4] and nominal[0].n == 5 and nominal[0].first == 0
    assert nominal[0].world == WorldConfig(kappa=0.15, rician_k=6.0) and nominal[0].options["learn_allocation"]
    dep = {s.arm: s for s in ex.shards(ex.get_experiment("stress_deploy"), prof)}
    beta = {s.arm: s for s in ex.shards(ex.get_experiment("stress_beta"), prof)}
    assert beta["beta=0.01"].key == dep["nominal"].key                 # R1, R2 and R6 share one nominal run
    assert set(dep) == set(es.MISMATCH + es.OBSERVATION)
    for name in ("stress_deploy", "stress_beta", "stress_deploy25"):
        exp = ex.get_experiment(name)
        trained = {s.key for n in exp.needs for s in ex.shards(ex.get_experiment(n), prof)}
        for s in ex.shards(exp, prof):
            t = deployment.training_shard(s)
            assert t.key in trained, (name, s.arm)                     # its training runs first
            assert "deploy" not in t.options and t.world == s.world    # trained on the nominal channel
    d25 = ex.shards(ex.get_experiment("stress_deploy25"), prof)
    assert len(d25) == 5 * len(dep) and {s.key for s in d25 if s.first == 0} == {s.key for s in dep.values()}
    assert {s.options["deploy"]["world"].get("nu") for s in dep.values()} == {None, 2.2, 2.5}


TINY = ex.Profile("test", trials=2, budgets={"l4v": {"max_updates": 2, "train_slots": 30},
                                               "mpc": {"inner_steps": 2, "horizon": 4}})
TRAIN = {"l4v": {**es.NOMINAL_TRAINING, "eval_rollouts": 2}}
WORLD = {"kappa": 0.15, "rician_k": 6.0, "horizon": 60, "num_users": 2, "area_size": 4.0}
TINY_TRAIN = ex.Experiment("tiny_train", methods=("l4v",), world=WORLD, options=TRAIN)
TINY_DEPLOY = ex.Experiment("tiny_deploy", methods=("l4v",), world=WORLD, options=TRAIN, needs=("tiny_train",),
                            arms={c: {"l4v": {"deploy": es.CONDITIONS[c]}} for c in ("nominal", "severe", "both")})


def _patch_l4v_solve(monkeypatch, fn):
    """The runner calls the registry's ``solve`` (methods.get), not the module attribute;
    the spy keeps ``solve``'s signature, which the runner reads (a planner without
    ``eval_rollouts`` is run once per held-out draw)."""
    methods.get("l4v")                                     # load the built-in registry first
    fn = functools.wraps(l4v.METHOD.solve)(fn)
    monkeypatch.setitem(methods._REGISTRY, "l4v", dataclasses.replace(l4v.METHOD, solve=fn))
    monkeypatch.setattr(l4v, "solve", fn)


def test_mismatch_is_used_only_at_deployment(tmp_path, monkeypatch):
    """Training runs once, on the nominal channel; the deployment rows come from the frozen
    policies under the mismatched channel, with no training call; the nominal condition
    reproduces the training shard's own evaluation rows exactly."""
    monkeypatch.setitem(ex.EXPERIMENTS, "tiny_train", TINY_TRAIN)
    seen, real = [], l4v.solve

    def spy(scenarios, world, **kw):
        seen.append(world)
        return real(scenarios, world, **kw)
    _patch_l4v_solve(monkeypatch, spy)
    rows = ex.run(TINY_DEPLOY, TINY, data_root=tmp_path, progress=False)
    assert len(seen) == 1 and (seen[0].kappa, seen[0].rician_k, seen[0].nu) == (0.15, 6.0, 2.0)
    assert set(rows.arm) == {"nominal", "severe", "both"} and len(rows) == 3 * 2 * 2
    sev = rows[rows.arm == "severe"]
    assert (sev["deploy.kappa"] == 0.40).all() and (sev["deploy.rician_k"] == 0).all() and (sev["deploy.nu"] == 2.5).all()
    assert (rows["world.kappa"] == 0.15).all()                        # the world the policies were trained on
    assert (rows.updates == 2).all() and (rows.faults[rows.arm == "both"] == "user_bias+mask").all()
    train = ex.run(TINY_TRAIN, TINY, data_root=tmp_path, progress=False, compute=False)
    nom = rows[rows.arm == "nominal"].reset_index(drop=True)
    cols = ["scenario", "rollout", "completion_slots", "success", "delivered", "energy", "path_length", "lower_bound"]
    pd.testing.assert_frame_equal(nom[cols], train[cols].reset_index(drop=True))
    # the deployed trajectories are the training shard's own evaluation, bit for bit
    arts_t = ex.load_artifacts(TINY_TRAIN, TINY, data_root=tmp_path)[("l4v", None)]
    arts_d = ex.load_artifacts(TINY_DEPLOY, TINY, data_root=tmp_path)[("l4v", None, "nominal")]
    assert torch.equal(arts_t["trajectories"]["positions"], arts_d["trajectories"]["positions"])
    # a new condition later needs no retraining: the deployment reads the saved weights
    _patch_l4v_solve(monkeypatch, lambda *a, **k: pytest.fail("deployment must not train"))
    more = dataclasses.replace(TINY_DEPLOY, arms={"mild": {"l4v": {"deploy": es.CONDITIONS["mild"]}}})
    assert len(ex.run(more, TINY, data_root=tmp_path, progress=False)) == 4


def test_deployment_without_its_training_is_refused(tmp_path, monkeypatch):
    monkeypatch.setitem(ex.EXPERIMENTS, "tiny_train", TINY_TRAIN)
    alone = dataclasses.replace(TINY_DEPLOY, needs=())
    with pytest.raises(ex._manifest.ShardError, match="executes the policies of training shard .* not finished"):
        ex.run(alone, TINY, data_root=tmp_path, progress=False)


def test_planners_plan_on_the_mean_channel_of_the_deployment():
    """MPC and TSP under a mismatched channel: one row per (trial, rollout), executed on the
    evaluation draws (every rollout differs), planning never given them."""
    world = WorldConfig(**WORLD)
    sc = sample_scenarios(world, 2, 0)
    from paper_artifact.methods import mpc
    calls = []

    def spy(scenarios, w, **kw):
        calls.append((w, kw["noise"]))
        return mpc.solve(scenarios, w, **kw)
    sol = deploy.deploy_method(spy, sc, world, es.CONDITIONS["severe"], seed=0, rollouts=3, inner_steps=2, horizon=4)
    w, noise = calls[0]
    assert (w.kappa, w.rician_k, w.nu) == (0.40, 0.0, 2.5) and noise.shape[0] == 6
    assert torch.equal(noise.unflatten(0, (2, 3)), evaluation_draws(w, 2, 3, 0))
    m = sol.metrics
    assert m.scenario.tolist() == [0, 0, 0, 1, 1, 1] and m.rollout.tolist() == [0, 1, 2] * 2
    assert sol.trajectories["positions"].shape[:2] == (2, 3)
    with pytest.raises(ValueError, match="applied to trained policies only"):
        deploy.deploy_method(spy, sc, world, es.CONDITIONS["masking"], seed=0, rollouts=1)
    assert fading(noise, w) is not None


# ---------------------------------------------------------------------------
# measures on planted tables
# ---------------------------------------------------------------------------

def _rows(arm, slots, success=None, tv=1e-3, seeds=5):
    """5 seeds x 5 rollouts of one condition; ``slots`` per rollout (25)."""
    slots = np.asarray(slots, dtype=float)
    success = slots < 500 if success is None else np.asarray(success)
    return pd.DataFrame({"arm": arm, "scenario": np.repeat(np.arange(seeds), 5), "rollout": np.tile(np.arange(5), seeds),
                         "completion_slots": slots, "success": success, "turn_variation": tv,
                         "turn_variation_resultant": tv / 2, "backlog_left": np.where(success, 0.0, 1.5),
                         "users_left": np.where(success, 0, 1), "hover_fraction": 0.1,
                         "final_gap": np.where(success, np.nan, np.linspace(0.1, 5, len(slots)))})


def _with_cap(median, n_capped, n=25):
    s = np.full(n, float(median))
    s[:n_capped] = 500
    s[n_capped:n_capped + 3] = median - 5
    return s


def test_panel_measures_and_r1_verdicts():
    t = pd.concat([_rows("nominal", _with_cap(60, 6)), _rows("mild", _with_cap(120, 8)),
                   _rows("severe", _with_cap(480, 14))])
    s = stress.panel(t, stress.MISMATCH).set_index("condition")
    assert s.loc["nominal", "median"] == 60 and s.loc["nominal", "success %"] == pytest.approx(76.0)
    assert s.loc["severe", "median"] == 500 and s.loc["severe", "capped"] == 14
    m = stress.measure_R1(t, [])
    assert m["value"]["monotone"] and m["complete"]
    assert claims.verdict("R1", m) == "reproduced"                   # 60/120/500; 76/68/44 %
    worse = pd.concat([t[t.arm != "mild"], _rows("mild", _with_cap(40, 0))])
    m2 = stress.measure_R1(worse, [])
    assert not m2["value"]["monotone"] and claims.verdict("R1", m2) == "not reproduced"
    gone = [type("S", (), {"arm": "severe", "first": 0, "n": 5})()]
    assert claims.verdict("R1", stress.measure_R1(t[t.arm != "severe"], gone)) == "incomplete"
    f = stress.failures(t, stress.MISMATCH).set_index("condition")
    assert f.loc["severe", "capped"] == 14 and f.loc["nominal", "median backlog left"] == 1.5
    assert f.loc["severe", "at an unserved user"] + f.loc["severe", "away from every unserved user"] == 14


def test_paired_tests_count_discordant_pairs():
    base = _rows("nominal", np.full(25, 50.0), success=np.r_[np.zeros(5, bool), np.ones(20, bool)])
    arm = _rows("masking", np.full(25, 50.0), success=np.r_[np.ones(4, bool), np.zeros(1, bool), np.ones(20, bool)])
    p = stress.paired_tests(pd.concat([base, arm]), ("nominal", "masking")).iloc[0]
    assert (p.lost, p.gained, p.success, p["success nominal"]) == (0, 4, 24, 20)
    assert p["McNemar p"] == pytest.approx(2 * 0.5 ** 4)             # exact binomial, 4 of 4 discordant
    assert 0.05 < p["Fisher p"] < 1


def test_seed_intervals_resample_seeds_not_rollouts():
    # seeds 0-19 always succeed, 20-24 never: any resample of seeds keeps whole seeds together
    ok = np.repeat(np.arange(25) < 20, 5)
    t = _rows("nominal", np.where(ok, 50.0, 500.0), success=ok, seeds=25)
    iv = stress.seed_intervals(t, ("nominal",), paper={"nominal": 76}).iloc[0]
    assert iv["success %"] == 80 and iv.rollouts == 125 and iv.seeds == 25
    assert iv["success 95 % low"] < 80 < iv["success 95 % high"] and iv["paper inside"]
    # every rate a resample can give is a multiple of 100/25 (whole seeds), never of 100/125
    pick = np.random.default_rng(0).integers(0, 25, (50, 25))
    assert np.allclose((100 * ok.reshape(25, 5)[pick].mean((1, 2))) % 4, 0)


def test_beta_panel_and_r6():
    tvs = {"beta=0": 1.43e-3, "beta=0.0025": 1.31e-3, "beta=0.01": 0.97e-3, "beta=0.04": 1.18e-3}
    meds = {"beta=0": 60, "beta=0.0025": 67, "beta=0.01": 67, "beta=0.04": 57}
    caps = {"beta=0": 4, "beta=0.0025": 7, "beta=0.01": 5, "beta=0.04": 2}
    t = pd.concat([_rows(a, _with_cap(meds[a], caps[a]), tv=tvs[a]) for a in tvs])
    s = stress.beta_panel(t).set_index("condition")
    assert s.loc["beta=0.01", "TV change %"] == pytest.approx(100 * (0.97 / 1.43 - 1))
    assert s.loc["beta=0.01", "slots change"] == 7 and s.loc["beta=0", "beta"] == 0
    m = stress.measure_R6(t, [])
    assert m["value"]["change %"]["TV at beta=0.01 vs 0"] == pytest.approx(-32.2, abs=0.1)
    assert claims.verdict("R6", m) == "reproduced"
    flat = t.assign(turn_variation=1e-3)
    assert claims.verdict("R6", stress.measure_R6(flat, [])) == "not reproduced"    # a 0 % change


def test_r2_and_the_three_nominal_numbers():
    t = pd.concat([_rows("nominal", _with_cap(57, 5)), _rows("location bias", _with_cap(56, 4)),
                   _rows("masking", _with_cap(49, 3)), _rows("both", _with_cap(49, 2))])
    m = stress.measure_R2(t, [])
    assert m["value"]["success %"] == {"nominal": 80, "location bias": 84, "masking": 88, "both": 92}
    assert claims.verdict("R2", m) == "reproduced"
    n = stress.nominal_medians(t[t.arm == "nominal"])
    assert n["paper median"].tolist() == [63, 57, 67] and (n["measured median"] == 57).all()
