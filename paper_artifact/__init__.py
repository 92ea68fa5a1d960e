"""Reproducible artifact of "Learn for Variation: Efficient AAV Trajectory Learning
through a Differentiable Wireless World Model" (L4V).

Six wings, bottom to top, each importing only its own and those below (``tools/import_graph.py``
checks it; ``tests/test_layers.py`` asserts it): ``world`` (the model, scenarios, energy, fleet,
obstacle, faults, the lower bound, the scorer), ``methods`` (one file per algorithm, the
batched nets, the registry), ``runs`` (specs, shards, the manifest, provenance, the executor),
``claims`` (the claim type and registry, bands, statistics, records), ``areas`` (one module or
folder per paper figure or table) and ``report`` (CLAIMS.md, the README's tables, verify, the
render driver).  ``files`` (paths and atomic writes) sits below them all.
"""
import os as _os
from pathlib import Path as _Path

# The notebook runner names the checkout it runs for (L4V_ROOT); a kernel whose
# environment resolves ``paper_artifact`` to another checkout (say, a virtual environment
# installed from elsewhere) would compute into and render from that checkout's data.
_expected = _os.environ.get("L4V_ROOT")
if _expected and _Path(_expected).resolve() != _Path(__file__).resolve().parent.parent:
    raise ImportError(f"paper_artifact was imported from {_Path(__file__).resolve().parent}, "
                      f"but this run is for the checkout {_expected} (L4V_ROOT)")

# torch's CPU kernels, and MKL's code path for its matrix products, pinned to AVX2 before
# torch is imported (here, the package's first import of it, and in every worker process,
# which imports the package to run a shard): every x86-64 reviewer machine has AVX2, not
# every one AVX-512, and the two sum floats in different orders.  A value already set
# (ATEN_CPU_CAPABILITY=default, MKL_CBWR=COMPATIBLE, ...) is kept; L4V_MKL_UNPINNED=1 leaves
# MKL's path to MKL, as it was for the shards that recorded none.
_os.environ.setdefault("ATEN_CPU_CAPABILITY", "avx2")
if _os.environ.get("L4V_MKL_UNPINNED") != "1":
    _os.environ.setdefault("MKL_CBWR", "AVX2")

from paper_artifact.world.model import WorldConfig, Scenarios, sample_scenarios  # noqa: E402,F401

__version__ = "0.1.0"
