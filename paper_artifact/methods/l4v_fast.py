"""L4V's training update and its executed missions in one compiled call each (``fast=True``).

The eager path (``l4v_loss.training_loss``, differentiated by autograd through a ``Tape``,
then ``clip_grad_norm_per_scenario`` and ``MaskedAdam``) dispatches some 80 torch operations
per lockstep slot, forward and backward, and some 200 per update, at 10 to 40 microseconds
each whatever the batch, and every rollout of a batch lasts as long as its slowest
scenario: at the batch sizes of a shard a slot costs its dispatch, not its arithmetic.
Here one update of the still-training rows is one call into a small C++ kernel
(``l4v_kernel.cpp``, ``Trainer.step``), scenario by scenario: each scenario's rollout runs
exactly to its own completion (or the slot cap), its loss terms are summed in double, the
adjoint of its rollout is accumulated into its own weight gradient, and the gradient is
clipped and the AdamW step taken in place.  No slot-row is spent on a scenario that has
finished, and nothing is dispatched per slot or per parameter.  ``execute`` runs a trained
policy's closed loop the same way.

It is the same objective as ``training_loss`` and the same gradient up to float rounding:
a finished scenario's later slots carry zero weight in every loss term (``training_loss``'s
mask), so they contribute nothing to the loss or the gradient, and stopping there is exact
(``tests/test_l4v_fast.py`` compares loss and gradients with autograd's in float64).  It
does not round like the eager path (another order of summation, double loss sums), so its
rows are not the committed shards' bits: it is opt-in (``L4VConfig.fast``; ``--fast`` of the
runners), and the shards computed with it carry the option in their key.  A scenario's
numbers do not depend on the batch it is trained in.

Supported: both headings (``tanh``, ``vector``), the equal split, the learned allocation
head and the allocation rule, deterministic or stochastic channel (training draws ``xi``),
every loss weight (per-row ``weights`` too), ``WorldConfig`` worlds (not a ``RowWorld``);
``check`` names what is not.

The kernel is compiled once per machine with the system's C++ compiler (``$CXX``, else
``c++``/``g++``; a few seconds) into a cache folder (``$L4V_KERNEL_CACHE``, else
``~/.cache/l4v-artifact``), named by a digest of its source, flags and compiler, and loaded
with ``ctypes``.  Built without fused multiply-adds or reassociation (with AVX2 where the
CPU has it, which changes no bit): its results depend on its inputs, IEEE arithmetic and
the C library's ``exp``/``log1p``/``tanh``/``atan2``/``sin``/``cos``/``pow``.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

import torch

from paper_artifact.world.energy import ROTARY_WING

__all__ = ["Trainer", "rollout_gradient", "rollout_losses", "execute", "check", "supported", "available", "library"]

SOURCE = Path(__file__).with_name("l4v_kernel.cpp")
FLAGS = ("-O3", "-std=c++17", "-shared", "-fPIC", "-ffp-contract=off", "-fno-math-errno")


def isa_flags() -> tuple:
    """``-mavx2`` where the CPU has it: wider vectors, the same bits (every sum is taken in
    the order the source writes, and no multiply-add is fused; tested against the baseline
    build)."""
    return ("-mavx2",) if torch.backends.cpu.get_cpu_capability() in ("AVX2", "AVX512") else ()


def supported(cfg, world=None) -> str | None:
    """Why ``cfg`` (and ``world``) cannot take the fast path; None: it can."""
    if world is not None and type(world).__name__ != "WorldConfig":
        return f"a {type(world).__name__} world (the fast path takes one WorldConfig)"
    return None


def check(cfg, world) -> None:
    why = supported(cfg, world)
    if why is not None:
        raise ValueError(f"l4v: fast=True does not support {why}; use fast=False")


# ---------------------------------------------------------------------------
# building and loading the kernel
# ---------------------------------------------------------------------------

_lib = None
_failed: str | None = None    # why the kernel could not be had, once that is known: not retried
_lock = threading.Lock()


def _compiler() -> str | None:
    for name in (os.environ.get("CXX"), "c++", "g++", "clang++"):
        if name and shutil.which(name):
            return name
    return None


def cache_dir() -> Path:
    if os.environ.get("L4V_KERNEL_CACHE"):
        return Path(os.environ["L4V_KERNEL_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "l4v-artifact"


def available() -> bool:
    """Whether the kernel can be built (a C++ compiler is on the path) or is built."""
    try:
        library()
        return True
    except RuntimeError:
        return False


def library():
    """The loaded kernel, built first if this machine's cache does not hold it.  A process that
    could not get it (no compiler, a failed build) raises the same error again without trying
    again: ``available`` is asked for every shard expansion of a profile that prefers the fast
    path."""
    global _lib, _failed
    with _lock:
        if _lib is not None:
            return _lib
        if _failed is not None:
            raise RuntimeError(_failed)
        try:
            _lib = _build()
        except RuntimeError as err:
            _failed = str(err)
            raise
        return _lib


def _build():
    """Compile the kernel into the cache unless it is there, and load it."""
    cxx = _compiler()
    if cxx is None:
        raise RuntimeError("l4v: fast=True needs a C++ compiler (set CXX, or install g++)")
    try:
        version = subprocess.run([cxx, "--version"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as err:
        raise RuntimeError(f"l4v: the C++ compiler {cxx!r} does not run: {err}") from None
    flags = FLAGS + isa_flags()
    digest = hashlib.sha256(SOURCE.read_bytes() + repr(flags).encode() + version.encode()).hexdigest()[:16]
    folder = cache_dir()
    path = folder / f"l4v_kernel-{digest}.so"
    if not path.exists():
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=folder)
        os.close(fd)
        try:
            res = subprocess.run([cxx, *flags, str(SOURCE), "-o", tmp], capture_output=True, text=True)
            if res.returncode != 0:
                raise RuntimeError(f"l4v: building the fast kernel failed:\n{res.stderr[-2000:]}")
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    lib = ctypes.CDLL(str(path))
    P = ctypes.c_void_p
    for name in ("l4v_rollout_f32", "l4v_rollout_f64"):
        fn = getattr(lib, name)
        fn.restype = ctypes.c_int
        fn.argtypes = [P] * 16 + [ctypes.c_int]
    for name in ("l4v_step_f32", "l4v_step_f64"):
        fn = getattr(lib, name)
        fn.restype = ctypes.c_int
        fn.argtypes = [P] * 13 + [ctypes.c_int64] + [P] * 7
    for name in ("l4v_execute_f32", "l4v_execute_f64"):
        fn = getattr(lib, name)
        fn.restype = ctypes.c_int
        fn.argtypes = [P] * 9 + [ctypes.c_int] + [P] * 7
    return lib


# ---------------------------------------------------------------------------
# one rollout per scenario, and its gradient
# ---------------------------------------------------------------------------

def _consts(world, cfg) -> torch.Tensor:
    k = ROTARY_WING
    return torch.tensor([world.v_max, world.tau, world.delta, world.sigma2, world.eta, world.area_size,
                         world.done_threshold, world.nu / 2.0, cfg.position_penalty, cfg.c_v, cfg.preact_l2,
                         k["P0"], k["Pi"], k["U_tip"], k["v0"], k["d0"], k["rho"], k["s"], k["A"]],
                        dtype=torch.float64)


def _ptr(t: torch.Tensor | None):
    # the caller holds ``t`` until the call returns (a pointer does not keep it alive)
    return None if t is None else ctypes.c_void_p(t.data_ptr())


def _ptrs(ts):
    return (ctypes.c_void_p * len(ts))(*(t.data_ptr() for t in ts))


HEADS = {"tanh": 0, "vector": 1}
ALLOCATIONS = {"equal": 0, "learned": 1, "rule": 2}


def _kinds(heading: str, learned: bool, rule: bool) -> tuple[int, int]:
    return HEADS[heading], ALLOCATIONS["learned" if learned else "rule" if rule else "equal"]


def _head_width(heading: str, learned: bool, N: int) -> int:
    return (2 if heading == "tanh" else 3) + (N if learned else 0)


def _tensors(Ws, bs, scenarios, heading, learned):
    Ws = [W.detach().contiguous() for W in Ws]
    bs = [b.detach().contiguous() for b in bs]
    dtype = Ws[0].dtype
    if dtype not in (torch.float32, torch.float64):
        raise ValueError(f"l4v: the fast path computes in float32 or float64, got {dtype}")
    N = scenarios.demand.shape[1]
    if Ws[-1].shape[2] != _head_width(heading, learned, N):
        raise ValueError(f"l4v: the fast path needs {_head_width(heading, learned, N)} policy outputs for "
                         f"heading={heading!r}{' with the allocation head' if learned else ''}, "
                         f"got {Ws[-1].shape[2]}")
    dims = torch.tensor([Ws[0].shape[1], *(W.shape[2] for W in Ws)], dtype=torch.int64)
    users, start, demand = (x.detach().to(dtype).contiguous() for x in
                            (scenarios.users, scenarios.start, scenarios.demand))
    return Ws, bs, dims, users, start, demand


def _call(Ws, bs, scenarios, world, cfg, xi, weights, grad: bool):
    lib = library()
    Ws, bs, dims, users, start, demand = _tensors(Ws, bs, scenarios, cfg.heading, cfg.learn_allocation)
    dtype = Ws[0].dtype
    B, N = scenarios.demand.shape
    slots = cfg.train_slots or world.horizon
    if xi is not None:
        if xi.dim() != 3 or xi.shape[0] != B or xi.shape[1] < slots or xi.shape[2] != N:
            raise ValueError(f"l4v: training fading of shape {tuple(xi.shape)}, expected {(B, slots, N)}")
        xi = xi[:, :slots].detach().to(dtype).contiguous()
    weights = weights or {}

    def per_row(x):
        return torch.as_tensor(x, dtype=torch.float64).expand(B).contiguous()
    scale = (1.0 / demand.sum(-1)).double() if cfg.normalize_by_demand else per_row(1.0)
    gamma = per_row(weights.get("energy_gamma", cfg.energy_gamma))
    beta = per_row(weights.get("smooth_beta", cfg.smooth_beta))
    ints = torch.tensor([B, N, slots, len(Ws), *_kinds(cfg.heading, cfg.learn_allocation, cfg.heuristic_allocation)],
                        dtype=torch.int64)
    consts = _consts(world, cfg)
    terms = torch.zeros(B, 5, dtype=torch.float64)
    loss = torch.zeros(B, dtype=torch.float64)
    dWs = [torch.zeros_like(W) for W in Ws] if grad else []
    dbs = [torch.zeros_like(b) for b in bs] if grad else []
    fn = lib.l4v_rollout_f32 if dtype == torch.float32 else lib.l4v_rollout_f64
    rc = fn(_ptr(ints), _ptr(dims), _ptr(consts), _ptrs(Ws), _ptrs(bs), _ptr(users), _ptr(start), _ptr(demand),
            _ptr(xi), _ptr(scale), _ptr(gamma), _ptr(beta), _ptr(terms), _ptr(loss),
            _ptrs(dWs) if grad else None, _ptrs(dbs) if grad else None, int(grad))
    if rc != 0:
        raise ValueError(f"l4v: the fast kernel takes at most 8 layers, got {len(Ws)}")
    return loss, terms, dWs, dbs


class Trainer:
    """The update of ``l4v_train.train`` on the fast path, in one call per update
    (``train(step=trainer.step)``): for every still-training row its rollout and gradient
    (``rollout_gradient``'s), then, where loss and gradient are finite, the gradient clipped
    to the global norm ``grad_clip`` and one AdamW step of ``opt`` (a ``nets.MaskedAdam``
    over the network's ``W1, b1, W2, b2, ...``), in place on the network, the moments and
    the step counts, as ``clip_grad_norm_per_scenario`` and ``MaskedAdam.step`` do (up to
    rounding).  Per update nothing is dispatched per slot or per parameter."""

    def __init__(self, mlp, opt, scenarios, world, cfg, weights=None):
        check(cfg, world)
        self.lib = library()
        self.params, self.m, self.v, self.steps = opt.params, opt.m, opt.v, opt.steps
        for t in (*self.params, *self.m, *self.v, self.steps):
            if not t.is_contiguous():
                raise ValueError("l4v: the fast path updates contiguous parameters in place")
        Ws, bs = list(mlp.weights), list(mlp.biases)
        _, _, self.dims, self.users, self.start, self.demand = _tensors(Ws, bs, scenarios, cfg.heading,
                                                                        cfg.learn_allocation)
        self.dtype = Ws[0].dtype
        B, N = scenarios.demand.shape
        self.slots = cfg.train_slots or world.horizon
        self.N = N
        weights = weights or {}

        def per_row(x):
            return torch.as_tensor(x, dtype=torch.float64).expand(B).contiguous()
        self.scale = (1.0 / self.demand.sum(-1)).double() if cfg.normalize_by_demand else per_row(1.0)
        self.gamma = per_row(weights.get("energy_gamma", cfg.energy_gamma))
        self.beta = per_row(weights.get("smooth_beta", cfg.smooth_beta))
        self.ints = torch.tensor([B, N, self.slots, len(Ws), *_kinds(cfg.heading, cfg.learn_allocation,
                                                                   cfg.heuristic_allocation)], dtype=torch.int64)
        self.consts = _consts(world, cfg)
        b1, b2 = opt.betas
        self.adam = torch.tensor([opt.lr, b1, b2, opt.eps, opt.weight_decay, cfg.grad_clip], dtype=torch.float64)
        # the parameters, moments: W1, b1, W2, b2, ... (the optimiser's order); the kernel reads
        # the weights and biases as two lists
        self.W_ptrs, self.b_ptrs = _ptrs(self.params[0::2]), _ptrs(self.params[1::2])
        self.m_ptrs, self.v_ptrs = _ptrs(self.m), _ptrs(self.v)
        self.fn = self.lib.l4v_step_f32 if self.dtype == torch.float32 else self.lib.l4v_step_f64

    @torch.no_grad()
    def step(self, idx: torch.Tensor, xi: torch.Tensor | None = None):
        """One update of the rows ``idx`` (``xi``: their training fading ``[len(idx), slots, N]``):
        returns their loss (float64, rounded to the weights' dtype as the eager loss is), their
        executed slots and whether each was finite (a row that is not is left unchanged)."""
        idx = idx.to(torch.int64).contiguous()
        n = len(idx)
        if xi is not None:
            if xi.dim() != 3 or xi.shape[0] != n or xi.shape[1] < self.slots or xi.shape[2] != self.N:
                raise ValueError(f"l4v: training fading of shape {tuple(xi.shape)}, expected {(n, self.slots, self.N)}")
            xi = xi[:, :self.slots].detach().to(self.dtype).contiguous()
        loss = torch.empty(n, dtype=torch.float64)
        executed = torch.empty(n, dtype=torch.float64)
        finite = torch.empty(n, dtype=torch.int64)
        rc = self.fn(_ptr(self.ints), _ptr(self.dims), _ptr(self.consts), self.W_ptrs, self.b_ptrs, _ptr(self.users),
                     _ptr(self.start), _ptr(self.demand), _ptr(xi), _ptr(self.scale), _ptr(self.gamma),
                     _ptr(self.beta), _ptr(idx), n, _ptr(self.adam), self.m_ptrs, self.v_ptrs, _ptr(self.steps),
                     _ptr(loss), _ptr(executed), _ptr(finite))
        if rc != 0:
            raise ValueError("l4v: the fast kernel takes at most 8 layers")
        return loss.to(self.dtype).double(), executed.to(self.dtype), finite.bool()


@torch.no_grad()
def rollout_gradient(Ws, bs, scenarios, world, cfg, xi=None, weights=None):
    """Each scenario's closed-loop training rollout of its network (``Ws, bs``: ``[B,in,out]``,
    ``[B,out]``) on ``scenarios``, to its own completion: the per-scenario loss ``[B]``, the
    executed slots ``[B]`` (in the weights' dtype) and the gradients ``(dWs, dbs)`` of the
    loss, as ``training_loss`` and its backward pass give them up to rounding.  ``xi``: the
    training fading ``[B, slots, N]`` (None: deterministic); ``weights``: per-row loss
    weights (``l4v_loss.ROW_WEIGHTS``)."""
    loss, terms, dWs, dbs = _call(Ws, bs, scenarios, world, cfg, xi, weights, grad=True)
    dtype = Ws[0].dtype
    return loss.to(dtype), terms[:, 0].to(dtype), (dWs, dbs)


@torch.no_grad()
def rollout_losses(Ws, bs, scenarios, world, cfg, xi=None, weights=None) -> dict:
    """The rollout alone (no gradient): per-scenario ``loss`` and the loss terms' sums
    (``executed``, ``stage``, ``preact``, ``smooth``, ``energy``), float64."""
    loss, terms, _, _ = _call(Ws, bs, scenarios, world, cfg, xi, weights, grad=False)
    return {"loss": loss, **dict(zip(("executed", "stage", "preact", "smooth", "energy"), terms.unbind(1)))}


@torch.no_grad()
def execute(policy, scenarios, world, *, slots: int | None = None, noise: torch.Tensor | None = None,
            stop_when_done: bool = True):
    """A frozen ``L4VPolicy`` in closed loop: ``world.closed_loop_rollout(policy, ...)``'s
    result (the ``Rollout`` and the actions: ``speed``, ``z`` (tanh heading), ``heading``,
    ``alloc`` (with an allocation)) in one call, up to float rounding.  ``noise``: standard
    normals ``[B, slots, N, 3]`` of a stochastic channel."""
    from paper_artifact.world.model import Rollout, fading
    scenarios.check_world(world)
    lib = library()
    learned, rule = policy.learn_allocation, policy.heuristic
    Ws, bs, dims, users, start, demand = _tensors(list(policy.mlp.weights), list(policy.mlp.biases), scenarios,
                                                  policy.heading, learned)
    dtype = Ws[0].dtype
    B, N = scenarios.demand.shape
    T = world.horizon if slots is None else slots
    xi = fading(noise, world)
    if xi is not None:
        xi = xi[:, :T].to(dtype).contiguous()
    ints = torch.tensor([B, N, T, len(Ws), *_kinds(policy.heading, learned, rule)], dtype=torch.int64)
    consts = _consts(world, _NoLoss())     # held here: the kernel reads its memory
    pos, backlog = torch.empty(B, T + 1, 2, dtype=dtype), torch.empty(B, T + 1, N, dtype=dtype)
    rates = torch.empty(B, T, N, dtype=dtype)
    speed, heading = torch.empty(B, T, dtype=dtype), torch.empty(B, T, dtype=dtype)
    z = torch.empty(B, T, dtype=dtype) if policy.heading == "tanh" else None
    alloc = torch.empty(B, T, N, dtype=dtype) if learned or rule else None
    fn = lib.l4v_execute_f32 if dtype == torch.float32 else lib.l4v_execute_f64
    rc = fn(_ptr(ints), _ptr(dims), _ptr(consts), _ptrs(Ws), _ptrs(bs), _ptr(users), _ptr(start), _ptr(demand),
            _ptr(xi), int(stop_when_done), _ptr(pos), _ptr(backlog), _ptr(rates), _ptr(speed), _ptr(heading),
            _ptr(z), _ptr(alloc))
    if rc != 0:
        raise ValueError(f"l4v: the fast kernel takes at most 8 layers, got {len(Ws)}")
    acts = {"speed": speed, **({"z": z} if z is not None else {}), "heading": heading,
            **({"alloc": alloc} if alloc is not None else {})}
    return Rollout(pos, backlog, rates), acts


class _NoLoss:
    """The loss fields ``_consts`` reads, for an execution (no loss)."""

    position_penalty, c_v, preact_l2 = 0.0, 1.0, 0.0
