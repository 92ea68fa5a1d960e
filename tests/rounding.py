"""Where "bit for bit" is promised, and what is promised elsewhere.

torch's vectorised CPU kernels are chosen by instruction set (``torch.backends.cpu.
get_cpu_capability()``), and they add in different orders. The committed shards were computed
on Intel Xeons, where these tests passed bit for bit: a shard re-runs exactly, and a scenario's
result does not depend on the batch it is solved in (exactly for L4V, to 1e-5 for MPC). That
those Xeons ran torch's AVX-512 kernels is inferred from their kind, not read off them. On an
AVX2 machine (measured: an AMD EPYC) sums round differently, and differently with the batch
size; ``ATEN_CPU_CAPABILITY=default`` restores MPC's batch independence there, MKL's own switches
do not. So the same computation agrees only to rounding there, measured: L4V's floats to about
1e-12 relative, SCA's to 2e-6 (path length; energy 7e-10), its float32 headings to 2e-4. MPC's
closed loop amplifies that rounding: its trajectories part, and a mission can end a slot earlier
or later. The tests say so per case instead of skipping: exact where the instruction set is the
one that promised it, to rounding (or for MPC to a slot) elsewhere. The rule and its tolerances
are ``paper_artifact.report.verify``'s, so a reviewer's spot check and the tests accept the same.
"""
import pandas as pd
import torch

from paper_artifact.report.verify import BITWISE, ROW_ATOL, RTOL, tensors_close


def frames_equal(a: pd.DataFrame, b: pd.DataFrame) -> None:
    """Bit for bit on AVX-512; elsewhere integers and text exactly, floats to ``RTOL`` / ``ROW_ATOL``."""
    if BITWISE:
        pd.testing.assert_frame_equal(a, b, check_exact=True)
    else:
        pd.testing.assert_frame_equal(a, b, check_exact=False, rtol=RTOL, atol=ROW_ATOL)


def tensors_equal(a: torch.Tensor, b: torch.Tensor) -> bool:
    """Bit for bit on AVX-512; elsewhere to ``RTOL`` / ``ATOL``; NaN where NaN either way."""
    return tensors_close(a, b, 0.0 if BITWISE else RTOL)
