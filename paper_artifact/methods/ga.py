"""GA: the genetic-algorithm baseline (paper Sec. VI-B), trials x population on one axis.

An individual is a plan of ``horizon`` (500) displacement vectors ``g[t]``, each with
norm <= v_max; the AAV flies ``q[t+1] = q[t] + g[t]``.  Every trial (scenario) evolves its
own population of 300, and all ``B x 300`` individuals of a generation are scored by ONE
batched rollout on the shared world model.  One generation, per trial, as in the
released DEAP loop:

    offspring = tournament(population, k=300, size=5)          (with replacement)
    adjacent pairs: two-point crossover with probability 0.7
    each individual: mutation with probability 0.3 (1 - gen / max_generations),
        each gene with probability 0.1: 80% perturb heading U(+-0.4) rad and length
        U(+-0.08) v_max (clamped to [0, v_max]), 20% a fresh random vector
    evaluate the changed individuals; hall of fame (size 1) <- best ever
    elitism: the hall-of-fame individual replaces the WORST offspring

Fitness (minimised; ``ga_fitness``): ``T^2 + 20000 * unfinished``, with ``T`` the completion slot of the
plan (``horizon`` if it never finishes) and ``unfinished`` the total backlog left at ``T``
when the mission did not succeed.  The initial population is the released "smart" one:
every gene is ``(w* - q[0]) / horizon + U(+-0.05)`` per coordinate (``w*`` the user with
the largest demand), rescaled to norm v_max if longer.

The executed plan is the hall-of-fame individual, flown with ``world.rollout`` (speed =
gene norm, heading = atan2) and scored by ``mission_metrics``.

Deviations from the released code
---------------------------------
- Fitness channel: the shared world model (natural-log rate with sigma^2, delta clamp on
  the squared distance, rate served at the post-move position q[t+1], success when the
  total backlog < success_tol * N) instead of the released fitness (log2, no sigma^2,
  clamp 0.001 on the distance, pre-move position, every user d_i <= 1e-3 N).  Reason: all
  methods optimise and are scored on one channel; the released GA optimised a harsher
  channel than the one it was evaluated on.
- Evaluation: the best plan is executed on the world model and scored by
  ``mission_metrics`` (the released GA re-simulated it with a third rate formula and
  logged zero rates for finished users).  Reason: metrics are never computed by a method.
- Elitism replaces the worst offspring with the hall-of-fame individual; the released code
  sorts the offspring and overwrites the BEST one (its comment says "worst").  Reason:
  bug; with the fix the best individual of a generation is never thrown away.
- The mutation decay is ``0.3 (1 - gen / max_generations)``, gen = 1..max_generations;
  the released code hard-codes 5000 (identical at the default budget).  Reason: a
  smaller budget keeps the same schedule shape.
- The smart initialisation aims from the start: ``(w* - q[0]) / horizon``; the released
  code uses ``w* / 500`` from the origin (identical for the paper's origin start).
- ``patience`` (off by default = the released "always run every generation") optionally
  stops a trial whose best fitness has not improved for that many generations.
- Randomness: one torch generator per trial (``trial_generator(seed, first+i, "method")``)
  instead of the global NumPy / Python RNGs, so trial i depends only on (seed, first+i).
- The released file does not parse (the tournament operator's name is split over two
  lines); the intended DEAP tournament of size 5 is implemented.
- Only individuals changed by crossover or mutation are re-evaluated (DEAP's usual
  ``invalid_ind`` convention; the fitness is deterministic, so results do not depend on
  it); ``metrics.fitness_evaluations`` counts them, ``metrics.updates`` = generations run.
- Timing: ``train_seconds`` is the batch's wall clock (initial population included, as in
  the released ``time.time()`` interval) divided by the number of trials.

Released-faithful options (off by default; for the attribution study)
---------------------------------------------------------------------
Each deviation of the fitness channel and of elitism above is a switch of ``GAConfig``, so
its effect can be measured alone; ``fidelity="released"`` turns every one on:

- ``fitness_log2``: the rate in bits, ``log2(1 + snr)``, instead of nats;
- ``fitness_sigma2=False``: the released fitness drops sigma^2 from the SNR;
- ``fitness_distance_clamp=1e-3``: clamp the distance (not the squared distance) below at
  1e-3, i.e. ``max(|q - w|, 1e-3)^2`` instead of ``max(|q - w|^2, delta)``;
- ``fitness_premove``: serve slot ``t`` at the pre-move position ``q[t]`` (slot 0 at the start);
- ``fitness_per_user_done``: success when every user has ``d_i <= success_tol * N`` (not the
  total), and the ``penalty * unfinished`` term whenever the total left exceeds it;
- ``elitism="best"``: the hall-of-fame individual overwrites the best offspring.

``released_scoring=True`` adds the column ``released_eval_slots``: the executed plan
re-simulated with the released GA's own evaluation formula (log2, with sigma^2, distance
clamp 1e-3, pre-move, per-user done test, the cap), which is how the paper's GA numbers were
made.  Scoring never changes otherwise: ``completion_slots`` and every other column are
``mission_metrics`` on the shared world model.  (The released preset leaves it off: scoring
is a separate arm of the attribution study.)
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields, replace

import torch

from paper_artifact.world.solution import Solution, check_budget, mission_metrics
from paper_artifact.world.model import (Scenarios, WorldConfig, freeze_after_completion, rollout,
                                        trial_generator)
from paper_artifact.methods.ga_fitness import (PENALTY, RELEASED_EVALUATION, FitnessChannel, fitness,
                                               fitness_reference, fitness_reference_released)
from paper_artifact.methods.rl.checkpoint import fingerprint
from paper_artifact.methods.spec import Method, replay_executor, validate_config

__all__ = ["GAConfig", "FitnessChannel", "RELEASED", "RELEASED_EVALUATION", "solve", "fitness",
           "fitness_reference", "fitness_reference_released", "smart_init", "offspring", "crossover",
           "mutate", "Draws", "draw"]


@dataclass(frozen=True)
class GAConfig:
    """Hyperparameters, in one place; defaults are the paper's / the released code's."""

    population: int = 300            # paper: population 300
    max_generations: int = 5000      # paper: "at most 5000"; released: always exactly 5000
    crossover_prob: float = 0.7      # paper: crossover 0.7 (per adjacent pair)
    mutation_prob: float = 0.3       # paper: mutation 0.3 (per individual) ...
    mutation_decay: bool = True      # ... released: times (1 - gen / max_generations)
    gene_mutation_prob: float = 0.1  # released: per-gene rate inside the mutation
    perturb_prob: float = 0.8        # released: small perturbation, else a random vector
    heading_perturb: float = 0.4     # released: heading += U(+-0.4) rad
    length_perturb: float = 0.08     # released: length += U(+-0.08) v_max
    tournament_size: int = 5         # released: DEAP selTournament(tournsize=5)
    init_noise: float = 0.05         # released smart init: U(+-0.05) per coordinate
    penalty: float = PENALTY         # released fitness: T^2 + 20000 * unfinished
    patience: int | None = None      # optional early stop (None: run every generation)
    # released-faithful switches (module docstring); the defaults are the shared channel
    fidelity: str = "artifact"                   # "released": every switch below on
    fitness_log2: bool = False                   # released: log2
    fitness_sigma2: bool = True                  # released: no sigma^2 in the fitness
    fitness_distance_clamp: float | None = None  # released: 1e-3 on the distance
    fitness_premove: bool = False                # released: served at q[t]
    fitness_per_user_done: bool = False          # released: every d_i <= success_tol N
    elitism: str = "worst"                       # released: "best" (overwrites the best offspring)
    released_scoring: bool = False               # add released_eval_slots

    def __post_init__(self):
        if self.fidelity == "released":  # the preset: every released switch on
            for k, v in RELEASED.items():
                object.__setattr__(self, k, v)
        validate_config(self, choices={"fidelity": ("artifact", "released"), "elitism": ("worst", "best")},
                        unit=[f.name for f in fields(self) if f.name.endswith("_prob")],
                        at_least={"population": 2, "max_generations": 1, "tournament_size": 1, "patience": 1},
                        positive=("fitness_distance_clamp",))

    @property
    def channel(self) -> "FitnessChannel":
        return FitnessChannel(self.fitness_log2, self.fitness_sigma2, self.fitness_distance_clamp,
                              self.fitness_premove, self.fitness_per_user_done)


# The released GA's fitness channel and elitism (released-code notes, Sec. 3).
RELEASED = dict(fitness_log2=True, fitness_sigma2=False, fitness_distance_clamp=1e-3,
                fitness_premove=True, fitness_per_user_done=True, elitism="best")


# ---------------------------------------------------------------------------
# Variation operators (pure, vectorised; the random numbers come from ``draw``)
# ---------------------------------------------------------------------------

def smart_init(scenarios: Scenarios, world: WorldConfig, population: int, noise: float,
               gens: list[torch.Generator]) -> torch.Tensor:
    """The released initial population ``[B,P,G,2]``: drift towards the largest-demand
    user that arrives at the last slot, plus uniform noise, each gene capped at v_max."""
    B, G = len(scenarios), world.horizon
    target = scenarios.users[torch.arange(B), scenarios.demand.argmax(1)]              # [B,2]
    drift = (target - scenarios.start) / G
    u = torch.stack([torch.rand(population, G, 2, generator=g, dtype=scenarios.dtype) for g in gens])
    genes = drift[:, None, None] + noise * (2 * u - 1)
    norm = torch.linalg.vector_norm(genes, dim=-1, keepdim=True)
    return torch.where(norm > world.v_max, genes * (world.v_max / norm), genes)


def offspring(pop: torch.Tensor, rows: torch.Tensor, winner: torch.Tensor, do: torch.Tensor,
              cx1: torch.Tensor, cx2: torch.Tensor) -> torch.Tensor:
    """Selection and DEAP two-point crossover: the children ``[A,P,G,2]`` of the trials
    ``rows [A]`` of ``pop [B,P,G,2]``.  Child ``j`` starts as a copy of individual
    ``winner[a, j]``; where ``do[a, c]``, the adjacent pair ``(2c, 2c+1)`` swaps its genes
    ``cx1 <= t < cx2`` (``do``, ``cx1``, ``cx2``: ``[A,P//2]``).  Only data moves (whole plans
    are copied, then each pair's two children are written as one choice per gene), so the
    children are the parents' bits."""
    A, P = winner.shape
    C, G = do.shape[-1], pop.shape[2]
    flat, first = pop.flatten(0, 1), rows[:, None] * pop.shape[1]

    def plans(who):   # whole plans, row by row (an advanced index would address each gene)
        return torch.view_as_complex(flat.index_select(0, (first + who).flatten()).view(A, -1, G, 2))
    even, odd = plans(winner[:, 0:2 * C:2]), plans(winner[:, 1:2 * C:2])     # a gene moves as one complex number
    # the segment, empty where the pair does not cross (small integers: the comparisons are the cost)
    small = torch.int16 if G < torch.iinfo(torch.int16).max else torch.int32
    t = torch.arange(G, dtype=small)
    seg = (t >= cx1.to(small)[..., None]) & (t < torch.where(do, cx2, cx1).to(small)[..., None])   # [A,C,G]
    child = torch.empty(A, P, G, dtype=even.dtype)
    torch.where(seg, odd, even, out=child[:, 0:2 * C:2])
    torch.where(seg, even, odd, out=child[:, 1:2 * C:2])
    if P > 2 * C:     # an odd population's last individual has no mate
        child[:, 2 * C:] = plans(winner[:, 2 * C:])
    return torch.view_as_real(child)


def crossover(genes: torch.Tensor, do: torch.Tensor, cx1: torch.Tensor, cx2: torch.Tensor) -> torch.Tensor:
    """Two-point crossover of the adjacent pairs of ``genes [A,P,G,2]`` (``offspring`` with
    every individual selected once, at its own position); returns the children, a new tensor."""
    A, P = genes.shape[:2]
    return offspring(genes, torch.arange(A), torch.arange(P).expand(A, P), do, cx1, cx2)


def mutate(genes: torch.Tensor, u: torch.Tensor, world: WorldConfig, cfg: GAConfig) -> torch.Tensor:
    """The released gene mutation, applied to genes ``[K,2]`` with uniforms ``u [K,5]``:
    perturb heading and length (length kept in ``[0, v_max]``) or draw a fresh vector."""
    v_max = world.v_max
    length = torch.linalg.vector_norm(genes, dim=-1)
    heading = torch.atan2(genes[:, 1], genes[:, 0])
    perturb = u[:, 0] < cfg.perturb_prob
    heading = torch.where(perturb, heading + cfg.heading_perturb * (2 * u[:, 1] - 1), 2 * math.pi * u[:, 3])
    length = torch.where(perturb, (length + cfg.length_perturb * v_max * (2 * u[:, 2] - 1)).clamp(0.0, v_max),
                         v_max * u[:, 4])
    return length[:, None] * torch.stack((torch.cos(heading), torch.sin(heading)), -1)


@dataclass
class Draws:
    """One generation's random numbers for ``A`` trials (drawn trial by trial)."""

    aspirants: torch.Tensor   # [A,P,k] tournament entrants, with replacement
    do_cx: torch.Tensor       # [A,P//2] pair crosses over
    cx1: torch.Tensor         # [A,P//2] segment start (inclusive)
    cx2: torch.Tensor         # [A,P//2] segment end (exclusive)
    mutant: torch.Tensor      # [A,P] individual is mutated
    where: torch.Tensor       # [K,3] (trial row, individual, gene) of the mutated genes
    u: torch.Tensor           # [K,5] uniforms of those genes' mutations


def draw(gens: list[torch.Generator], P: int, G: int, mutpb: float, cfg: GAConfig, dtype) -> Draws:
    """Draw a generation's numbers from each trial's own generator, in a fixed order, so
    that a trial's stream does not depend on which other trials share the batch."""
    asp, do, c1, c2, mut, where, us = [], [], [], [], [], [], []
    C = P // 2
    for a, g in enumerate(gens):
        asp.append(torch.randint(0, P, (P, cfg.tournament_size), generator=g))
        do.append(torch.rand(C, generator=g) < cfg.crossover_prob)
        # DEAP cxTwoPoint: cx1 ~ [1, G], cx2 ~ [1, G-1]; cx2 >= cx1 -> cx2 + 1, else swap
        p1 = torch.randint(1, G + 1, (C,), generator=g)
        p2 = torch.randint(1, G, (C,), generator=g)
        c1.append(torch.minimum(p1, p2))
        c2.append(torch.where(p2 >= p1, p2 + 1, p1))
        m = torch.rand(P, generator=g) < mutpb
        ind = m.nonzero().squeeze(1)
        hit = (torch.rand(len(ind), G, generator=g) < cfg.gene_mutation_prob).nonzero()
        mut.append(m)
        where.append(torch.stack((torch.full_like(hit[:, 0], a), ind[hit[:, 0]], hit[:, 1]), 1))
        us.append(torch.rand(len(hit), 5, generator=g, dtype=dtype))
    return Draws(torch.stack(asp), torch.stack(do), torch.stack(c1), torch.stack(c2), torch.stack(mut),
                 torch.cat(where), torch.cat(us))


# ---------------------------------------------------------------------------
# The evolutionary loop
# ---------------------------------------------------------------------------

def _evaluate(genes, scen, rows_scen, world, cfg):
    return fitness(genes, scen.users[rows_scen], scen.demand[rows_scen], scen.start[rows_scen], world,
                   cfg.penalty, cfg.channel)


# what a GA run's state is between two generations (saved and restored by ``checkpoint``)
_STATE = ("pop", "fit", "slots", "hof", "hof_fit", "hof_slots", "active", "stale", "updates", "hist_fit",
          "hist_slots", "evaluations")


def solve(scenarios: Scenarios, world: WorldConfig, *, seed: int, first: int = 0,
          progress: bool = False, checkpoint=None, **budget) -> Solution:
    """Evolve one population per scenario and execute each one's best plan.

    ``budget`` overrides ``GAConfig`` fields (e.g. ``max_generations``, ``population``).
    Scenario ``i``'s result depends only on ``(seed, first + i)`` and its own layout.
    ``checkpoint`` (a ``methods.rl.checkpoint.Checkpoint``): the whole state between two
    generations (populations, hall of fame, histories, every trial's generator) is saved when
    due and resumed from, so a run killed after a save ends exactly as an uninterrupted one
    (tested); a paper-budget shard of the released-faithful GA runs for up to an hour.
    """
    check_budget("ga", budget, GAConfig)
    scenarios.check_world(world)
    cfg = replace(GAConfig(), **budget)
    B, P, G, dtype = len(scenarios), cfg.population, world.horizon, scenarios.dtype
    gens = [trial_generator(seed, first + i, "method") for i in range(B)]
    fp = None if checkpoint is None else fingerprint(
        cfg, scenarios, world, cfg, seed, first, modules=("paper_artifact.methods.ga_fitness", "paper_artifact.world.model"))
    saved = None if checkpoint is None else checkpoint.load(fp)

    t0 = time.perf_counter() - (saved["elapsed"] if saved else 0.0)
    if saved:
        st, start = saved["state"], saved["next_generation"]
        pop, fit, slots, hof, hof_fit, hof_slots, active, stale, updates, hist_fit, hist_slots, evaluations = (
            st[k] for k in _STATE)
        for g, state in zip(gens, saved["generators"], strict=True):
            g.set_state(state)
    else:
        start = 1
        hist_fit = torch.full((B, cfg.max_generations), math.nan, dtype=torch.float64)
        hist_slots = torch.full((B, cfg.max_generations), math.nan, dtype=torch.float64)
        evaluations = torch.zeros(B, dtype=torch.int64)
        pop = smart_init(scenarios, world, P, cfg.init_noise, gens)                    # [B,P,G,2]
        fit, slots = _evaluate(pop.flatten(0, 1), scenarios, torch.arange(B).repeat_interleave(P), world, cfg)
        fit, slots = fit.view(B, P), slots.view(B, P)
        evaluations += P
        best = fit.argmin(1)                                   # hall of fame: first best
        hof, hof_fit, hof_slots = pop[torch.arange(B), best], fit[torch.arange(B), best], slots[torch.arange(B), best]
        active = torch.ones(B, dtype=torch.bool)
        stale = torch.zeros(B, dtype=torch.int64)
        updates = torch.zeros(B, dtype=torch.int64)

    bar = _progress(cfg.max_generations, progress)
    bar.update(start - 1)
    for gen in range(start, cfg.max_generations + 1):
        if checkpoint is not None and checkpoint.due():
            values = (pop, fit, slots, hof, hof_fit, hof_slots, active, stale, updates, hist_fit, hist_slots,
                      evaluations)
            checkpoint.save({"fingerprint": fp, "next_generation": gen, "elapsed": time.perf_counter() - t0,
                             "state": {k: v.clone() for k, v in zip(_STATE, values, strict=True)},
                             "generators": [g.get_state() for g in gens]})
        if not bool(active.any()):
            break
        idx = active.nonzero().squeeze(1)
        A, rows = len(idx), torch.arange(len(idx))
        mutpb = cfg.mutation_prob * ((1 - gen / cfg.max_generations) if cfg.mutation_decay else 1.0)
        r = draw([gens[i] for i in idx.tolist()], P, G, mutpb, cfg, dtype)

        # tournament: the first of the fittest entrants wins (DEAP's max over aspirants)
        f = fit[idx]
        winner = r.aspirants.gather(-1, f.gather(1, r.aspirants.flatten(1)).view_as(r.aspirants)
                                    .argmin(-1, keepdim=True)).squeeze(-1)             # [A,P]
        off = offspring(pop, idx, winner, r.do_cx, r.cx1, r.cx2)                       # [A,P,G,2]
        f_off, s_off = f.gather(1, winner), slots[idx].gather(1, winner)

        k = r.where
        off[k[:, 0], k[:, 1], k[:, 2]] = mutate(off[k[:, 0], k[:, 1], k[:, 2]], r.u, world, cfg)
        changed = r.mutant.clone()
        C = P // 2
        changed[:, 0:2 * C:2] |= r.do_cx
        changed[:, 1:2 * C:2] |= r.do_cx

        # ONE batched evaluation of every changed individual of every trial
        ca, cp = changed.nonzero(as_tuple=True)
        f_new, s_new = _evaluate(torch.view_as_real(torch.view_as_complex(off)[ca, cp]), scenarios,
                                 idx[ca], world, cfg)
        f_off[ca, cp], s_off[ca, cp] = f_new, s_new
        evaluations.index_add_(0, idx, changed.sum(1))

        # hall of fame (strict improvement only), then elitism on the worst offspring
        b = f_off.argmin(1)
        better = f_off[rows, b] < hof_fit[idx]
        up = idx[better]
        hof[up], hof_fit[up], hof_slots[up] = off[rows[better], b[better]], f_off[rows[better], b[better]], \
            s_off[rows[better], b[better]]
        worst = f_off.argmax(1) if cfg.elitism == "worst" else b   # released: the best is overwritten
        off[rows, worst], f_off[rows, worst], s_off[rows, worst] = hof[idx], hof_fit[idx], hof_slots[idx]
        if A == B:
            pop, fit, slots = off, f_off, s_off
        else:  # a stopped trial's population is never touched again
            pop[idx], fit[idx], slots[idx] = off, f_off, s_off

        updates[idx] += 1
        hist_fit[idx, gen - 1] = f_off.min(1).values
        hist_slots[idx, gen - 1] = hof_slots[idx].double()
        stale[idx] = torch.where(better, torch.zeros_like(stale[idx]), stale[idx] + 1)
        if cfg.patience is not None:
            active[idx[stale[idx] >= cfg.patience]] = False
        bar.update(1)
        bar.set_postfix(active=int(active.sum()), best_slots=int(hof_slots.min()))
    bar.close()
    train_seconds = (time.perf_counter() - t0) / B

    t1 = time.perf_counter()
    speed = torch.linalg.vector_norm(hof, dim=-1)
    heading = torch.atan2(hof[..., 1], hof[..., 0])
    roll = rollout(scenarios, world, speed, heading)
    exec_seconds = (time.perf_counter() - t1) / B
    metrics = mission_metrics(scenarios, world, roll, train_seconds=train_seconds,
                              exec_seconds=exec_seconds, updates=updates, first=first)
    metrics["fitness_evaluations"] = evaluations.numpy()
    if cfg.released_scoring:   # the released GA's own evaluation of the executed plan
        _, t_rel = fitness(hof, scenarios.users, scenarios.demand, scenarios.start, world, cfg.penalty,
                           RELEASED_EVALUATION)
        metrics["released_eval_slots"] = t_rel.numpy()
    n = int(updates.max())
    frozen, flown = freeze_after_completion(roll, speed, world)   # the plan's remaining genes are never flown
    return Solution(method="ga", metrics=metrics,
                    trajectories={"positions": frozen.positions, "backlog": frozen.backlog, "speed": flown,
                                  "heading": heading},
                    history={"best_fitness": hist_fit[:, :n], "best_slots": hist_slots[:, :n]},
                    policy=hof)


def _progress(total, enabled):
    from tqdm.auto import tqdm
    return tqdm(total=total, desc="ga generations", disable=not enabled, leave=False)


METHOD = Method(
    name="ga", label="GA", config=GAConfig, solve=solve, execute=replay_executor, role="comparator",
    trained=True, color="tab:orange", marker="s", fast=True, released_name="ga",
    columns=("fitness_evaluations", "released_eval_slots"),
    budgets={"smoke": {"max_generations": 20}, "quick": {"max_generations": 30}}, paper_times=(2369.0, None))
