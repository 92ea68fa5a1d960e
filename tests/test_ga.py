"""Tests of the batched genetic-algorithm baseline (``paper_artifact.methods.ga``)."""
import math
import time

import numpy as np
import pytest
import torch

from paper_artifact.world.bounds import completion_lower_bound
from paper_artifact.methods import ga
from paper_artifact.world.model import (Scenarios, WorldConfig, completion_slots, rollout, sample_scenarios,
                                        trial_generator)

from .resume import killed_then_resumed

torch.set_num_threads(1)

WORLD = WorldConfig(num_users=2)
EASY = Scenarios.from_arrays([[[3.0, 3.0], [-3.0, 2.0]], [[-2.5, -3.5], [3.5, -1.0]]],
                             [[3.0, 2.5], [2.2, 3.6]])
SMALL = dict(population=30, max_generations=20)


@pytest.fixture(scope="module")
def easy():
    return ga.solve(EASY, WORLD, seed=0, **SMALL)


def hover_slots(scenarios, world):
    zeros = torch.zeros(len(scenarios), world.horizon, dtype=scenarios.dtype)
    return completion_slots(rollout(scenarios, world, zeros, zeros).backlog, world)


def random_plans(M, G, v_max, gen, dtype=torch.float64):
    heading = 2 * math.pi * torch.rand(M, G, generator=gen, dtype=dtype)
    length = v_max * torch.rand(M, G, generator=gen, dtype=dtype)
    return torch.stack((length * torch.cos(heading), length * torch.sin(heading)), -1)


# --- the common checks -------------------------------------------------------------

def test_beats_hovering_and_respects_bounds(easy):
    m = easy.metrics
    assert (m.completion_slots.values < hover_slots(EASY, WORLD).numpy()).all()
    assert (m.max_step <= WORLD.v_max + 1e-6).all()
    assert (m.completion_slots >= m.lower_bound).all()
    assert m.success.all()
    assert (m.updates == SMALL["max_generations"]).all()
    assert (m.lower_bound.values == completion_lower_bound(EASY, WORLD).numpy()).all()


def test_same_seed_identical_and_other_seed_differs(easy):
    again = ga.solve(EASY, WORLD, seed=0, **SMALL)
    for k in ("positions", "backlog", "speed", "heading"):
        assert torch.equal(easy.trajectories[k], again.trajectories[k])
    assert torch.equal(easy.policy, again.policy)
    assert np.array_equal(easy.metrics.completion_slots, again.metrics.completion_slots)
    other = ga.solve(EASY, WORLD, seed=1, **SMALL)
    assert not torch.equal(easy.policy, other.policy)


def test_trial_independent_of_batch_size():
    world = WorldConfig()
    batch = sample_scenarios(world, 3, seed=5)
    budget = dict(population=20, max_generations=12)
    together = ga.solve(batch, world, seed=3, **budget)
    alone = ga.solve(batch[1], world, seed=3, first=1, **budget)
    assert torch.equal(together.policy[1], alone.policy[0])
    assert torch.equal(together.trajectories["positions"][1], alone.trajectories["positions"][0])
    assert torch.equal(together.history["best_fitness"][1], alone.history["best_fitness"][0])
    cols = ["scenario", "completion_slots", "delivered", "energy", "fitness_evaluations"]
    assert together.metrics.iloc[[1]][cols].reset_index(drop=True).equals(alone.metrics[cols])


def test_budget_keys_are_checked():
    with pytest.raises(ValueError, match="max_generations"):
        ga.solve(EASY, WORLD, seed=0, generations=3)
    with pytest.raises(ValueError, match="crossover_prob"):
        ga.solve(EASY, WORLD, seed=0, crossover_prob=1.5)


# --- fitness ------------------------------------------------------------------------

def test_batched_fitness_equals_per_individual_loop():
    # far users: wandering plans never finish (penalty branch), planned tours do
    world = WorldConfig(num_users=2, area_size=30.0)
    users = torch.tensor([[12.0, 9.0], [-6.0, -11.0]], dtype=torch.float64)
    demand = torch.tensor([3.5, 2.5], dtype=torch.float64)
    gen = torch.Generator().manual_seed(0)
    M, G = 24, world.horizon
    genes = random_plans(M, G, world.v_max, gen)
    for i in range(0, M, 2):  # fly to user 0 at some speed, then towards user 1
        to0 = users[0] / users[0].norm()
        speed = world.v_max * (0.5 + i / (2 * M))
        n0 = int(users[0].norm() / speed)
        genes[i, :n0] = speed * to0
        to1 = (users[1] - users[0]) / (users[1] - users[0]).norm()
        genes[i, n0:] = world.v_max * to1
    start = torch.tensor([[0.0, 0.0]], dtype=torch.float64).expand(M, 2)
    f, T = ga.fitness(genes, users.expand(M, -1, -1), demand.expand(M, -1), start, world)
    ref = [ga.fitness_reference(genes[i], users, demand, start[0], world) for i in range(M)]
    assert T.tolist() == [r[1] for r in ref]
    assert (T < G).any() and (T == G).any()          # both branches exercised
    torch.testing.assert_close(f, torch.tensor([r[0] for r in ref], dtype=torch.float64),
                               rtol=1e-12, atol=0.0)
    assert (f[T == G] > G ** 2).all()                # unfinished plans pay the penalty


def test_fitness_matches_executed_rollout(easy):
    # the plan GA selected, scored by the world model's own rollout, gives the same slot
    best = easy.history["best_slots"][:, -1]
    assert np.array_equal(best.numpy().astype(int), easy.metrics.completion_slots.values)


# --- operators ----------------------------------------------------------------------

def test_crossover_preserves_genes_per_pair_position():
    gen = torch.Generator().manual_seed(1)
    A, P, G = 3, 9, 40          # odd population: the last individual has no mate
    genes = random_plans(A * P, G, 0.2, gen, torch.float32).view(A, P, G, 2)
    cfg = ga.GAConfig(population=P, crossover_prob=0.7)
    r = ga.draw([torch.Generator().manual_seed(s) for s in range(A)], P, G, 0.3, cfg, torch.float32)
    assert (r.cx1 >= 1).all() and (r.cx1 < r.cx2).all() and (r.cx2 <= G).all()
    out = ga.crossover(genes, r.do_cx, r.cx1, r.cx2)
    a, b, oa, ob = genes[:, 0:-1:2], genes[:, 1::2], out[:, 0:-1:2], out[:, 1::2]
    same = (oa == a).all(-1) & (ob == b).all(-1)
    swapped = (oa == b).all(-1) & (ob == a).all(-1)
    assert (same | swapped).all()                    # {a[t], b[t]} is kept at every position
    t = torch.arange(G)
    seg = r.do_cx[..., None] & (t >= r.cx1[..., None]) & (t < r.cx2[..., None])
    assert torch.equal(swapped & ~same, seg)         # exactly the two-point segment moved
    assert torch.equal(out[:, -1], genes[:, -1])
    assert r.do_cx.any() and not r.do_cx.all()


def test_offspring_are_the_selected_parents_genes_moved_as_a_gene_index_says():
    # reference: each child's gene t is parent source[a, j, t]'s gene t, the source being the
    # tournament winner or, inside a crossing pair's segment, its mate's winner
    gen = torch.Generator().manual_seed(4)
    B, P, G = 4, 11, 30
    pop = random_plans(B * P, G, 0.2, gen, torch.float32).view(B, P, G, 2)
    rows = torch.tensor([3, 0, 2])
    winner = torch.randint(0, P, (len(rows), P), generator=gen)
    cfg = ga.GAConfig(population=P, crossover_prob=0.7)
    r = ga.draw([torch.Generator().manual_seed(s) for s in range(len(rows))], P, G, 0.3, cfg, torch.float32)
    C = P // 2
    t = torch.arange(G)
    seg = torch.zeros(len(rows), P, G, dtype=torch.bool)
    seg[:, :2 * C] = (r.do_cx[..., None] & (t >= r.cx1[..., None]) & (t < r.cx2[..., None])).repeat_interleave(2, 1)
    mate = torch.arange(P)
    mate[0:2 * C:2] += 1
    mate[1:2 * C:2] -= 1
    source = torch.where(seg, winner[:, mate, None], winner[..., None])              # [A,P,G]
    expected = pop[rows[:, None, None], source, t]
    got = ga.offspring(pop, rows, winner, r.do_cx, r.cx1, r.cx2)
    assert torch.equal(got, expected)
    assert seg.any() and not seg.all()
    assert torch.equal(pop, random_plans(B * P, G, 0.2, torch.Generator().manual_seed(4), torch.float32)
                       .view(B, P, G, 2))                   # the population is not written


def test_mutation_and_init_never_exceed_v_max():
    world = WorldConfig()
    cfg = ga.GAConfig()
    gen = torch.Generator().manual_seed(2)
    K = 20000
    genes = random_plans(1, K, world.v_max, gen, torch.float32)[0]
    genes[: K // 4] *= world.v_max / torch.linalg.vector_norm(genes[: K // 4], dim=-1, keepdim=True)
    u = torch.rand(K, 5, generator=gen)
    u[: K // 8, 2] = 1.0                             # largest length increase on full-length genes
    for _ in range(5):                               # repeated mutation of the same genes
        genes = ga.mutate(genes, u, world, cfg)
        assert (torch.linalg.vector_norm(genes, dim=-1) <= world.v_max * (1 + 1e-6)).all()
        u = torch.rand(K, 5, generator=gen)
    sc = Scenarios.from_arrays([[5.0, 5.0], [-4.0, 1.0]], [2.0, 3.9])
    pop = ga.smart_init(sc, WORLD, 50, 0.05, [trial_generator(0, 0, "method")])
    assert (torch.linalg.vector_norm(pop, dim=-1) <= WORLD.v_max * (1 + 1e-6)).all()
    # the drift aims at the largest-demand user and arrives at the horizon
    torch.testing.assert_close(pop[0].sum(1).mean(0), torch.tensor([-4.0, 1.0]), atol=0.1, rtol=0)


@pytest.mark.parametrize("disruptive", [False, True])
def test_elitism_best_fitness_never_increases(easy, disruptive):
    # disruptive: every child is crossed and heavily mutated, so without elitism the
    # population's best would get worse from one generation to the next
    sol = easy if not disruptive else ga.solve(
        EASY, WORLD, seed=0, population=10, max_generations=15, crossover_prob=1.0,
        mutation_prob=1.0, mutation_decay=False, gene_mutation_prob=0.5, perturb_prob=0.0)
    best = sol.history["best_fitness"]                # best of the population after elitism
    assert (best[:, 1:] <= best[:, :-1]).all()
    assert (best[:, -1] < best[:, 0]).any() or disruptive
    # the executed plan is the individual with that fitness
    f, _ = ga.fitness(sol.policy, EASY.users, EASY.demand, EASY.start, WORLD)
    assert torch.equal(f, best[:, -1])


def test_patience_stops_a_trial_and_freezes_it():
    sol = ga.solve(EASY, WORLD, seed=0, population=20, max_generations=60, patience=4)
    m = sol.metrics
    assert (m.updates < 60).all() and m.updates.nunique() == 2   # each trial stops on its own
    hist = sol.history["best_fitness"]
    for i, n in enumerate(m.updates.tolist()):
        assert torch.isfinite(hist[i, :n]).all() and torch.isnan(hist[i, n:]).all()
        assert n > 4 and (hist[i, n - 4:n] == hist[i, n - 5]).all()  # no gain in the last window
        assert (hist[i, :n - 4] > hist[i, n - 5]).any() or n == 5


def test_an_interrupted_run_resumes_from_its_checkpoint_with_identical_results(tmp_path):
    """Killed after a save (here inside a generation's evaluation, one trial already stopped
    by ``patience``) and restarted, a run goes on from the save: same plans, rows and
    histories as an uninterrupted run; a save of another run is never resumed."""
    from paper_artifact.methods.rl.checkpoint import Checkpoint
    kw = dict(seed=0, population=20, max_generations=60, patience=4)
    ref = ga.solve(EASY, WORLD, **kw)
    stop = int(ref.metrics.updates.min()) + 3          # a generation after the first trial stopped
    # the initial population is the first evaluation
    out, ckpt = killed_then_resumed(ga, "_evaluate", stop + 1, lambda **c: ga.solve(EASY, WORLD, **kw, **c),
                                    tmp_path / "run.ckpt")
    assert ckpt.resumed == 1 and ckpt.restored_seconds > 0
    timing = ["train_seconds", "exec_seconds"]
    assert out.metrics.drop(columns=timing).equals(ref.metrics.drop(columns=timing))
    assert torch.equal(out.policy, ref.policy)
    assert all(torch.equal(out.trajectories[k], ref.trajectories[k]) for k in ref.trajectories)
    assert all(torch.allclose(out.history[k], ref.history[k], equal_nan=True, rtol=0, atol=0) for k in ref.history)
    other = Checkpoint(tmp_path / "run.ckpt", every=0)
    with pytest.warns(UserWarning, match="another run"):
        ga.solve(EASY, WORLD, checkpoint=other, **{**kw, "max_generations": 50})
    assert other.resumed == 0


@pytest.mark.slow
def test_speed_batched_vs_loops():
    """Fitness evaluations per second: all trials x population at once, against a Python
    loop over trials (same code, B = 1) and the plain per-individual loop."""
    world = WorldConfig()
    sc = sample_scenarios(world, 10, seed=0)
    budget = dict(max_generations=40)
    t = time.perf_counter()
    batched = ga.solve(sc, world, seed=0, **budget)
    t_batched = time.perf_counter() - t
    t = time.perf_counter()
    loop = [ga.solve(sc[i], world, seed=0, first=i, **budget) for i in range(len(sc))]
    t_loop = time.perf_counter() - t
    evals = batched.metrics.fitness_evaluations.sum()
    for i, one in enumerate(loop):   # the full-size run is batch-independent too
        assert torch.equal(batched.policy[i], one.policy[0])
    plans = batched.policy.repeat_interleave(100, 0)
    rows = torch.arange(len(sc)).repeat_interleave(100)
    t = time.perf_counter()
    ga.fitness(plans, sc.users[rows], sc.demand[rows], sc.start[rows], world)
    per_s_batched = len(plans) / (time.perf_counter() - t)
    t = time.perf_counter()
    for i in range(len(sc)):
        ga.fitness_reference(plans[100 * i], sc.users[i], sc.demand[i], sc.start[i], world)
    per_s_plain = len(sc) / (time.perf_counter() - t)
    print(f"\nGA evaluations/s: trials batched {evals / t_batched:.0f}, per-trial loop {evals / t_loop:.0f} "
          f"(ratio {t_loop / t_batched:.2f}); fitness batched {per_s_batched:.0f}/s vs per-individual "
          f"loop {per_s_plain:.0f}/s (ratio {per_s_batched / per_s_plain:.0f})")
    assert per_s_batched > 20 * per_s_plain


# --- released-faithful options (the attribution study) ------------------------------

def _tour_plans(world, users, M, gen):
    """Random plans, half of them flying a tour of the users (so both outcomes occur)."""
    genes = random_plans(M, world.horizon, world.v_max, gen)
    for i in range(0, M, 2):
        speed = world.v_max * (0.4 + i / (2 * M))
        to0 = users[0] / users[0].norm()
        n0 = int(users[0].norm() / speed)
        genes[i, :n0] = speed * to0
        to1 = (users[1] - users[0]) / (users[1] - users[0]).norm()
        genes[i, n0:] = world.v_max * to1
    return genes


@pytest.mark.parametrize("evaluation", [False, True])
def test_released_fitness_equals_a_literal_loop_of_the_released_formula(evaluation):
    world = WorldConfig(num_users=2, area_size=30.0)
    users = torch.tensor([[12.0, 9.0], [-6.0, -11.0]], dtype=torch.float64)
    demand = torch.tensor([3.5, 2.5], dtype=torch.float64)
    M = 16
    genes = _tour_plans(world, users, M, torch.Generator().manual_seed(3))
    start = torch.zeros(M, 2, dtype=torch.float64)
    channel = ga.RELEASED_EVALUATION if evaluation else ga.GAConfig(fidelity="released").channel
    f, T = ga.fitness(genes, users.expand(M, -1, -1), demand.expand(M, -1), start, world, channel=channel)
    ref = [ga.fitness_reference_released(genes[i], users, demand, world, evaluation=evaluation) for i in range(M)]
    assert T.tolist() == [r[1] for r in ref]
    assert (T < world.horizon).any() and (T == world.horizon).any()
    torch.testing.assert_close(f, torch.tensor([r[0] for r in ref], dtype=torch.float64), rtol=1e-9, atol=1e-6)
    # and it is a different channel from the shared one
    f_shared, T_shared = ga.fitness(genes, users.expand(M, -1, -1), demand.expand(M, -1), start, world)
    assert not torch.equal(T, T_shared)


def test_each_released_switch_changes_only_its_own_part():
    # one plan hovering 0.5 from user 0: the rates under each switch follow its formula alone
    world = WorldConfig(num_users=1)
    rel = torch.tensor([[[0.3, 0.4]]], dtype=torch.float64)          # distance 0.5, d^2 = 0.25
    base = float(ga.FitnessChannel().rate(rel, world))
    assert base == float(torch.log1p(torch.tensor(world.eta / (world.sigma2 * 0.25), dtype=torch.float64)))
    assert float(ga.FitnessChannel(log2=True).rate(rel, world)) == pytest.approx(base / math.log(2), rel=1e-12)
    assert float(ga.FitnessChannel(sigma2=False).rate(rel, world)) == pytest.approx(math.log1p(world.eta / 0.25))
    near = torch.tensor([[[0.0, 0.01]]], dtype=torch.float64)        # inside both clamps
    assert float(ga.FitnessChannel().rate(near, world)) == pytest.approx(math.log1p(world.eta / (world.sigma2 * world.delta)))
    assert float(ga.FitnessChannel(distance_clamp=1e-3).rate(near, world)) == \
        pytest.approx(math.log1p(world.eta / (world.sigma2 * 1e-4)))
    # pre-move: slot 0 is served at the start, so a plan that moves away at once still
    # gets one slot of the start's rate; per-user done is looser than the total test
    cfg = ga.GAConfig(fidelity="released")
    assert cfg.channel == ga.FitnessChannel(True, False, 1e-3, True, True) and cfg.elitism == "best"
    assert ga.GAConfig().channel.shared and ga.GAConfig().elitism == "worst"


def test_premove_and_per_user_done_switches():
    world = WorldConfig(num_users=2)
    users = torch.tensor([[[0.0, 0.0], [0.0, 0.0]]], dtype=torch.float64)   # both at the start
    thr = world.done_threshold
    rate = float(ga.FitnessChannel().rate(torch.tensor([[[0.0, 0.0]]], dtype=torch.float64), world))
    # two slots at the peak rate (inside the delta clamp: q[0] and q[1] = 0.2 away) suffice;
    # flying straight away, the post-move rule serves slot 1 at q[2] = 0.4 away, below the peak
    demand = torch.full((1, 2), 2 * world.tau * rate - thr / 4, dtype=torch.float64)
    away = torch.zeros(1, world.horizon, 2, dtype=torch.float64)
    away[..., 0] = world.v_max
    start = torch.zeros(1, 2, dtype=torch.float64)
    _, T_post = ga.fitness(away, users, demand, start, world)
    _, T_pre = ga.fitness(away, users, demand, start, world, channel=ga.FitnessChannel(premove=True))
    assert int(T_pre) == 2 and int(T_post) > 2
    # per-user done: 1.5 thr left in total, but each user below thr counts as done
    hover = torch.zeros(1, world.horizon, 2, dtype=torch.float64)
    demand = torch.full((1, 2), 3 * world.tau * rate + 0.75 * thr, dtype=torch.float64)
    _, T_total = ga.fitness(hover, users, demand, start, world)
    _, T_user = ga.fitness(hover, users, demand, start, world, channel=ga.FitnessChannel(per_user_done=True))
    assert int(T_user) == 3 and int(T_total) == 4


def test_released_preset_and_scoring_run_and_add_only_their_column(easy):
    rel = ga.solve(EASY, WORLD, seed=0, fidelity="released", released_scoring=True, **SMALL)
    assert "released_eval_slots" in rel.metrics and "released_eval_slots" not in easy.metrics
    assert set(easy.metrics.columns) == set(rel.metrics.columns) - {"released_eval_slots"}
    # the released evaluation is a re-simulation of the executed plan with its formula
    ref = [ga.fitness_reference_released(rel.policy[i], EASY.users[i], EASY.demand[i], WORLD, evaluation=True)[1]
           for i in range(len(EASY))]
    assert rel.metrics.released_eval_slots.tolist() == ref
    with pytest.raises(ValueError, match="fidelity"):
        ga.GAConfig(fidelity="paper")
    with pytest.raises(ValueError, match="elitism"):
        ga.GAConfig(elitism="middle")
    with pytest.raises(ValueError, match="fitness_distance_clamp"):
        ga.GAConfig(fitness_distance_clamp=0.0)
