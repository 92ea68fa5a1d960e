"""L4V's opt-in fast path (``methods.l4v_fast``) against the eager path, side by side in one run.

    PYTHONPATH=. python benchmarks/bench_l4v_fast.py [--quick] [--compile] [--job] [--out FILE]

(a) per lockstep slot: one training rollout and its gradient of B untrained scenarios
    (``train_slots=96``), at B = 1, 10, 40, 200: the eager path (``training_loss`` through a
    ``Tape``, autograd), the fast path (one C++ call), and with ``--compile`` the same slot
    arithmetic as torch code (the rollout's adjoint written out, as in the kernel) with each
    chunk of ``CHUNK`` slots, forward and backward, under ``torch.compile`` (inductor, dynamic
    batch).  Arms alternate, the fastest of ``--repeats`` kept; the slot-rows each arm computed
    are recorded (the fast path stops a scenario at its own completion).
(b) one solve of 10 default scenarios with the quick budget (80 updates, convergence rule
    on): eager and fast, the whole update loop (rollout, gradient, clipping, Adam).
(c) one default mission, batch 1, no grad, the committed paper policy of the default setting
    (its median-completion scenario): ``closed_loop_rollout`` against ``l4v_fast.execute``,
    warmed, median of 30 each (alternating).
(d) with ``--job``: 200 default scenarios x 2000 updates, convergence rule on, fast path,
    measured (not extrapolated); with ``--job-eager`` the eager path too (about 10 minutes).

One thread; the load average is recorded.  Results: ``benchmarks/results/bench_l4v_fast.json``.
"""
from __future__ import annotations

import argparse
import functools
import math
import os
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from paper_artifact.runs import experiments as E  # noqa: E402
from paper_artifact.runs import provenance  # noqa: E402
from paper_artifact.files import ROOT, write_json  # noqa: E402
from paper_artifact.methods import l4v, l4v_fast  # noqa: E402
from paper_artifact.methods.nets import BatchedMLP, Tape  # noqa: E402
from paper_artifact.world.model import WorldConfig, closed_loop_rollout, obs_dim, sample_scenarios

SLOTS = 96
CHUNK = 4


# ---------------------------------------------------------------------------
# the torch.compile arm: the kernel's arithmetic as torch code, CHUNK slots per compiled call
# ---------------------------------------------------------------------------

def _forward(Ws, bs, q, d, users, alive, hprev, hasprev, valid, acc, c, *, K):
    v_max, tau, delta, sigma2, eta, area, thr, pp = (c[i] for i in range(8))
    saved = {k: [] for k in ("h0", "h1", "h2", "h3", "z", "sg", "m", "hasprev", "hprev", "q", "d")}
    for s in range(K):
        m = alive * valid[s]
        rel = users - q.unsqueeze(1)
        h = torch.cat((q, rel.flatten(1), d), 1)
        hs, x = [h], h.unsqueeze(1)
        for k in range(len(Ws)):
            x = torch.baddbmm(bs[k].unsqueeze(1), x, Ws[k])
            if k < len(Ws) - 1:
                x = torch.relu(x)
                hs.append(x.squeeze(1))
        z, sg = x[:, 0, 0], torch.sigmoid(x[:, 0, 1])
        speed, th = v_max * sg, math.pi * torch.tanh(z)
        qn = q + speed.unsqueeze(1) * torch.stack((torch.cos(th), torch.sin(th)), 1)
        reln = users - qn.unsqueeze(1)
        snr = eta / (sigma2 * (reln * reln).sum(-1).clamp(min=delta))
        dn = torch.clamp(d - tau * torch.log1p(snr), min=0.0)
        cost = dn.sum(-1) + pp * torch.relu(qn.abs().sum(-1) - area)
        acc = acc + torch.stack([m, m * cost, m * z * z, m * hasprev * (th - hprev) ** 2], 1).double()
        for key, val in zip(saved, (*hs, z, sg, m, hasprev, hprev, q, d)):
            saved[key].append(val)
        q, d, hprev, hasprev = qn, dn, th, torch.ones_like(hasprev)
        alive = alive * (dn.sum(-1) >= thr).to(alive.dtype)
    return (q, d, alive, hprev, hasprev, acc, *(torch.stack(v, 1) for v in saved.values()))


def _backward(Wts, saved, users, coef, lq, ld, lth, c, *, K):
    v_max, tau, delta, sigma2, eta, area, thr, pp = (c[i] for i in range(8))
    h0, h1, h2, h3, z, sg, m, hasprev, hprev, q, d = saved
    N, gs, hidden = d.shape[-1], [[None] * K for _ in Wts], (h1, h2, h3)
    for s in range(K - 1, -1, -1):
        ms, qs, ds, zs, sgs = m[:, s], q[:, s], d[:, s], z[:, s], sg[:, s]
        speed, th = v_max * sgs, math.pi * torch.tanh(zs)
        cth, sth = torch.cos(th), torch.sin(th)
        qn = qs + speed.unsqueeze(1) * torch.stack((cth, sth), 1)
        reln = users - qn.unsqueeze(1)
        r2 = (reln * reln).sum(-1)
        dist2 = r2.clamp(min=delta)
        snr = eta / (sigma2 * dist2)
        dd = ds - tau * torch.log1p(snr)
        ws = ms * coef[:, 0]
        ld = ld + ws.unsqueeze(1)
        a = qn.abs().sum(-1) - area
        lq = lq + (ws * pp * (a > 0).to(a.dtype)).unsqueeze(1) * torch.sign(qn)
        ldd = ld * (dd >= 0).to(dd.dtype)
        ldist = -tau * ldd / (1.0 + snr) * (-1.0) * snr / dist2 * (r2 >= delta).to(r2.dtype)
        lq = lq - (2.0 * reln * ldist.unsqueeze(-1)).sum(1)
        lspeed = lq[:, 0] * cth + lq[:, 1] * sth
        gsm = 2.0 * ms * hasprev[:, s] * coef[:, 2] * (th - hprev[:, s])
        lth_s = lth + speed * (lq[:, 1] * cth - lq[:, 0] * sth) + gsm
        lth = -gsm
        t = torch.tanh(zs)
        g = torch.stack((lth_s * math.pi * (1.0 - t * t) + 2.0 * ms * coef[:, 1] * zs,
                         lspeed * v_max * sgs * (1.0 - sgs)), 1)
        for k in range(len(Wts) - 1, -1, -1):
            gs[k][s] = g
            g = torch.bmm(g.unsqueeze(1), Wts[k]).squeeze(1)
            if k > 0:
                g = g * (hidden[k - 1][:, s] > 0).to(g.dtype)
        lq = lq + g[:, :2] - g[:, 2:2 + 2 * N].unflatten(1, (N, 2)).sum(1)
        ld = ldd + g[:, 2 + 2 * N:]
    return (lq, ld, lth, *(torch.stack(gk, 1) for gk in gs))


@functools.lru_cache(maxsize=None)
def _compiled(name):
    fn = functools.partial(_forward if name == "forward" else _backward, K=CHUNK)
    return torch.compile(fn, dynamic=True, fullgraph=True)


@torch.no_grad()
def compiled_rollout_gradient(Ws, bs, sc, world, cfg):
    """The released loss (no energy term, deterministic channel), rollout of ``cfg.train_slots``
    slots in chunks; finished rows are masked, not dropped (a dynamic batch would recompile
    less than it saves at these sizes)."""
    B, dtype = len(sc), Ws[0].dtype
    c = torch.tensor([world.v_max, world.tau, world.delta, world.sigma2, world.eta, world.area_size,
                      world.done_threshold, cfg.position_penalty], dtype=dtype)
    chunks = -(-cfg.train_slots // CHUNK)
    valid = (torch.arange(chunks * CHUNK) < cfg.train_slots).to(dtype).view(chunks, CHUNK)
    q, d, users = sc.start, sc.demand, sc.users
    alive, hprev, hasprev = torch.ones(B), torch.zeros(B), torch.zeros(B)
    acc, seg = torch.zeros(B, 4, dtype=torch.float64), []
    for k in range(chunks):
        q, d, alive, hprev, hasprev, acc, *saved = _compiled("forward")(Ws, bs, q, d, users, alive, hprev,
                                                                        hasprev, valid[k], acc, c)
        seg.append(saved)
        if not bool(alive.any()):
            break
    executed, stage, preact, smooth = acc.unbind(1)
    scale = 1.0 / sc.demand.sum(-1).double()
    sw = cfg.smooth_beta / (executed - 1).clamp(min=1)
    loss = scale * stage + cfg.preact_l2 * preact + sw * smooth
    coef = torch.stack((scale, torch.full_like(scale, cfg.preact_l2), sw), 1).to(dtype)
    Wts = [W.transpose(1, 2).contiguous() for W in Ws]
    lq, ld, lth = torch.zeros(B, 2), torch.zeros_like(d), torch.zeros(B)
    records = [[] for _ in Ws]
    for saved in reversed(seg):
        lq, ld, lth, *G = _compiled("backward")(Wts, saved, users, coef, lq, ld, lth, c)
        for k in range(len(Ws)):
            records[k].append(G[k])
    dWs, dbs = [], []
    for k in range(len(Ws)):
        X = torch.cat([s[k] for s in seg], 1)
        G = torch.cat(records[k][::-1], 1)
        dWs.append(torch.bmm(X.transpose(1, 2), G))
        dbs.append(G.sum(1))
    return loss, executed, (dWs, dbs)


# ---------------------------------------------------------------------------
# (a) per slot
# ---------------------------------------------------------------------------

def _eager(sc, mlp, world, cfg):
    Ws = [W.detach().requires_grad_() for W in mlp.weights]
    bs = [b.detach().requires_grad_() for b in mlp.biases]
    tape = Tape(Ws, bs)
    loss, executed = l4v.training_loss(l4v.L4VPolicy(mlp, world, False), tape.forward, sc, world, cfg)
    loss.sum().backward()
    dW, db = tape.grads()
    return loss.detach(), executed, (dW, db)


def _fast(sc, mlp, world, cfg):
    return l4v_fast.rollout_gradient(list(mlp.weights), list(mlp.biases), sc, world, cfg)


def _compile(sc, mlp, world, cfg):
    return compiled_rollout_gradient([W.detach() for W in mlp.weights], [b.detach() for b in mlp.biases],
                                     sc, world, cfg)


def per_slot(batches, repeats, with_compile):
    world, cfg = WorldConfig(), replace(l4v.L4VConfig(), train_slots=SLOTS)
    arms = {"eager": _eager, "fast": _fast, **({"compiled": _compile} if with_compile else {})}
    first_call = {}
    if with_compile:       # compiled once per process (dynamic batch; the batch of 1 is its own graph)
        for B in (10, 1):
            sc, mlp = sample_scenarios(world, B, seed=0), BatchedMLP(B, obs_dim(world.num_users), 2, seed=0)
            t = time.perf_counter()
            _compile(sc, mlp, world, cfg)
            first_call[f"compiled_first_call_B{B}_s"] = time.perf_counter() - t
    rows = []
    for B in batches:
        sc, mlp = sample_scenarios(world, B, seed=0), BatchedMLP(B, obs_dim(world.num_users), 2, seed=0)
        ref = _eager(sc, mlp, world, cfg)
        times, agree = {k: [] for k in arms}, {}
        for name, fn in arms.items():         # warm, and check every arm computes the same thing
            out = fn(sc, mlp, world, cfg)
            agree[name] = dict(loss_rel=float(((out[0] - ref[0]).abs() / ref[0].abs()).max()),
                               grad_rel=max(float((a - b).abs().max() / b.abs().max())
                                            for a, b in zip([*out[2][0], *out[2][1]], [*ref[2][0], *ref[2][1]])))
        for _ in range(repeats):
            for name, fn in arms.items():
                t = time.perf_counter()
                out = fn(sc, mlp, world, cfg)
                times[name].append(time.perf_counter() - t)
        slot_rows = {"eager": int(ref[1].max()) * B, "fast": int(ref[1].sum()), "compiled": int(ref[1].max()) * B}
        row = dict(scenarios=B, slots=SLOTS, **{f"{k}_ms_per_slot": 1e3 * min(v) / SLOTS for k, v in times.items()},
                   slot_rows={k: slot_rows[k] for k in arms}, agreement_float32=agree)
        for k in arms:
            if k != "eager":
                row[f"{k}_speedup"] = row["eager_ms_per_slot"] / row[f"{k}_ms_per_slot"]
        rows.append(row)
        print("  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()
                        if k not in ("slot_rows", "agreement_float32")), flush=True)
    return rows, first_call


# ---------------------------------------------------------------------------
# (b) a quick-budget solve, (c) one mission, (d) the 200 x 2000 job
# ---------------------------------------------------------------------------

def quick_solve(repeats):
    world = WorldConfig()
    sc = sample_scenarios(world, 10, seed=0)
    out = {}
    for _ in range(repeats):
        for fast in (False, True):
            t = time.perf_counter()
            sol = l4v.solve(sc, world, seed=0, max_updates=80, fast=fast)
            wall = time.perf_counter() - t
            r = out.setdefault("fast" if fast else "eager", dict(wall_s=[], scenario_slots=0, median_completion=0))
            r["wall_s"].append(wall)
            r["scenario_slots"] = float(sol.history["train_slots"].nansum())
            r["median_completion"] = float(sol.metrics.completion_slots.median())
    for r in out.values():
        r["wall_s"] = min(r["wall_s"])
    out["speedup"] = out["eager"]["wall_s"] / out["fast"]["wall_s"]
    print(f"quick solve (10 scenarios, 80 updates): eager {out['eager']['wall_s']:.1f} s, fast "
          f"{out['fast']['wall_s']:.2f} s, x{out['speedup']:.1f}", flush=True)
    return out


def mission(runs):
    """The committed default-setting paper shard's policy, its median-completion scenario."""
    s = next(s for s in E.shards(E.get_experiment("l4v_default"), "paper") if s.method == "l4v")
    path = s.path(ROOT / "data")
    table = E._manifest.verified_table(s, ROOT / "data")
    art = torch.load(path.with_suffix(".pt"), weights_only=True)
    T = torch.tensor(table.completion_slots.tolist())
    i = int((T.double() - T.double().median()).abs().argmin())
    slots = int(T[i])
    policy = l4v.policy_from_state({k: v[i:i + 1] for k, v in art["policy_state"].items()}, s.world)
    one = sample_scenarios(s.world, 1, s.seed, first=s.first + i)
    times = {"eager": [], "fast": []}
    with torch.no_grad():
        ref, _ = closed_loop_rollout(policy, one, s.world, slots=slots)
        got, _ = l4v_fast.execute(policy, one, s.world, slots=slots)
        for _ in range(5):
            closed_loop_rollout(policy, one, s.world, slots=slots)
            l4v_fast.execute(policy, one, s.world, slots=slots)
        for _ in range(runs):
            t = time.perf_counter()
            closed_loop_rollout(policy, one, s.world, slots=slots)
            times["eager"].append(time.perf_counter() - t)
            t = time.perf_counter()
            l4v_fast.execute(policy, one, s.world, slots=slots)
            times["fast"].append(time.perf_counter() - t)
    out = dict(shard=path.name, scenario=i, mission_slots=slots, runs=runs,
               eager_median_ms=1e3 * statistics.median(times["eager"]), eager_min_ms=1e3 * min(times["eager"]),
               fast_median_ms=1e3 * statistics.median(times["fast"]), fast_min_ms=1e3 * min(times["fast"]),
               max_position_difference=float((ref.positions - got.positions).abs().max()))
    print(f"one default mission ({slots} slots): eager {out['eager_median_ms']:.2f} ms, fast "
          f"{out['fast_median_ms']:.3f} ms (median of {runs})", flush=True)
    return out


def job(fast: bool):
    world = WorldConfig()
    sc = sample_scenarios(world, 200, seed=0)
    t = time.perf_counter()
    sol = l4v.solve(sc, world, seed=0, fast=fast)
    wall = time.perf_counter() - t
    m, slots = sol.metrics, sol.history["train_slots"]
    out = dict(path="fast" if fast else "eager", scenarios=200, budget=2000,
               seconds=float(m.train_seconds.iloc[0]) * 200,
               solve_wall_s=wall, updates_run=int(m.updates.max()), scenario_updates=int(m.updates.sum()),
               scenario_slots=float(slots.nansum()), median_completion_slots=float(m.completion_slots.median()),
               success_rate=float(m.success.mean()), converged=int((m.converged_at >= 0).sum()))
    print(f"200 x 2000 ({out['path']}): {out['seconds']:.0f} s training, median completion "
          f"{out['median_completion_slots']:.0f}, success {out['success_rate']:.0%}", flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a check: B = 1 and 10, one repeat, 5 mission runs")
    ap.add_argument("--compile", action="store_true", help="also the torch.compile arm (minutes to compile)")
    ap.add_argument("--job", action="store_true", help="also 200 scenarios x 2000 updates on the fast path")
    ap.add_argument("--job-eager", action="store_true", help="and on the eager path (about 10 minutes)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_l4v_fast.json"))
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    t0, load_before, probe = time.perf_counter(), list(os.getloadavg()), provenance.speed_probe()
    out = {"quick": args.quick}
    t = time.perf_counter()
    l4v_fast.library()
    out["kernel_load_s"] = time.perf_counter() - t
    batches = (1, 10) if args.quick else (1, 10, 40, 200)
    out["per_slot"], out["compile"] = per_slot(batches, 1 if args.quick else args.repeats, args.compile)
    if args.compile:
        out["compile"]["inductor_cache_dir"] = os.environ.get("TORCHINDUCTOR_CACHE_DIR", "(default)")
    out["quick_solve"] = quick_solve(1 if args.quick else 2)
    out["mission"] = mission(5 if args.quick else 30)
    if args.job or args.job_eager:
        out["job"] = [job(True)] + ([job(False)] if args.job_eager else [])
    out.update(speed_probe_before=probe, speed_probe_after=provenance.speed_probe(),
               **provenance.benchmark_record(load_before, t0))
    print(f"wrote {write_json(args.out, out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
