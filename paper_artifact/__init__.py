"""Reproducible artifact of "Learn for Variation: Efficient AAV Trajectory Learning
through a Differentiable Wireless World Model" (L4V).

Layers, each importing only those above it: ``world`` (the differentiable world model),
``nets`` (batched per-scenario networks), ``solution`` (the common result type and its
metrics), ``methods`` (one file per method), ``adjoint`` (the theory, executable),
``evaluate`` (timings), ``experiments`` (specs, profiles, shards), ``plots``, ``claims``.
"""
from .world import WorldConfig, Scenarios, sample_scenarios  # noqa: F401

__version__ = "0.1.0"
