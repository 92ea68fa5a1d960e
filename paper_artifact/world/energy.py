"""Propulsion energy: eq. (energy), Zeng & Zhang's rotary-wing model, and the energy of a slot
(eq. j_energy's summand)."""
from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from paper_artifact.world.model import WorldConfig

__all__ = ["ROTARY_WING", "propulsion_power", "energy_per_slot"]


ROTARY_WING = dict(P0=79.86, Pi=88.63, U_tip=120.0, v0=4.03, d0=0.6, rho=1.225, s=0.05, A=0.503)


def propulsion_power(v: torch.Tensor, c_v: float = 1.0, **constants) -> torch.Tensor:
    """Eq. (energy) at speed ``c_v v``; about 168.5 W at hover with the standard constants."""
    k = {**ROTARY_WING, **constants}
    vb = c_v * v
    v2 = vb * vb
    induced = torch.sqrt(torch.sqrt(1.0 + v2 * v2 / (4.0 * k["v0"] ** 4)) - v2 / (2.0 * k["v0"] ** 2))
    return (k["P0"] * (1.0 + 3.0 * v2 / k["U_tip"] ** 2) + k["Pi"] * induced
            + 0.5 * k["d0"] * k["rho"] * k["s"] * k["A"] * v2 * vb)


def energy_per_slot(v: torch.Tensor, world: WorldConfig, c_v: float = 1.0) -> torch.Tensor:
    """Energy ``P(c_v v) tau`` of each slot (eq. j_energy's summand)."""
    return propulsion_power(v, c_v) * world.tau
