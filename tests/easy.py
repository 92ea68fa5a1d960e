"""Easy instances shared by the method tests: two users in a 4 x 4 area, hand-placed far
enough apart that hovering at the start is slow, so "beats hovering" is a real check."""
from paper_artifact.world.model import Scenarios, WorldConfig

EASY = WorldConfig(num_users=2, area_size=4.0)
EASY_SCENARIOS = Scenarios.from_arrays([[[1.9, 1.8], [1.2, -1.9]], [[-1.9, -1.5], [-1.8, 1.7]],
                                        [[1.9, 0.2], [1.5, 1.9]], [[-1.8, 1.9], [-0.5, 1.9]]],
                                       [[2.5, 3.0], [2.0, 3.5], [3.0, 2.2], [2.8, 2.6]])


def hover_slots(scenarios, world):
    """Completion slots of hovering at the start: the bar every method must beat."""
    import torch
    from paper_artifact.world.model import completion_slots, rollout
    zeros = torch.zeros(len(scenarios), world.horizon)
    return completion_slots(rollout(scenarios, world, zeros, zeros).backlog, world)


def assert_common_guarantees(scenarios, world, metrics):
    """What every method must show on easy instances: the common metric columns, success,
    at most v_max per slot, never below the certified lower bound, faster than hovering."""
    import torch
    from paper_artifact.world.solution import METRIC_COLUMNS
    m = metrics
    assert list(m.columns[:len(METRIC_COLUMNS)]) == METRIC_COLUMNS and len(m) == len(scenarios)
    assert m.success.all()
    assert (m.max_step <= world.v_max + 1e-6).all()
    assert (m.completion_slots >= m.lower_bound).all()
    assert (torch.tensor(m.completion_slots.tolist()) < hover_slots(scenarios, world)).all()
