"""A run killed after a checkpoint save, then restarted: what the resume tests share."""
import pytest

from paper_artifact.methods.rl.checkpoint import Checkpoint


def killed_then_resumed(module, name: str, n: int, solve, path):
    """Call ``solve(checkpoint=...)`` with ``module.name`` raising ``KeyboardInterrupt`` on
    its ``n``-th call (saves every step: ``every=0``), then again with a fresh checkpoint on
    the same file; returns ``(solution, checkpoint)`` of the second run."""
    real, calls = getattr(module, name), []

    def killed(*a, **k):
        calls.append(1)
        if len(calls) == n:
            raise KeyboardInterrupt
        return real(*a, **k)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(module, name, killed)
        with pytest.raises(KeyboardInterrupt):
            solve(checkpoint=Checkpoint(path, every=0))
    ckpt = Checkpoint(path, every=0)
    return solve(checkpoint=ckpt), ckpt
