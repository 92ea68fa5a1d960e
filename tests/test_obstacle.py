"""The no-fly region: its construction, the hard collision indicator on segments between
slots, and the aware policy's collisions counted by that indicator."""
import math

import numpy as np
import pytest
import torch

from paper_artifact.world import fleet as F
from paper_artifact.world import obstacle
from paper_artifact.methods import l4v_nofly
from paper_artifact.world.solution import fleet_mission_metrics
from paper_artifact.world.model import WorldConfig

WORLD = WorldConfig(num_users=3, area_size=10.0, horizon=60)


def test_layouts_lie_behind_the_disc_and_are_counter_based():
    s = obstacle.sample_scenarios(WORLD, 20, seed=0)
    c, r = s.centre, s.radius
    assert torch.allclose(torch.linalg.vector_norm(c, dim=-1), torch.full((20,), obstacle.RHO))
    assert (r == obstacle.RADIUS).all()
    dist = torch.linalg.vector_norm(s.users - c[:, None], dim=-1)
    assert (dist > r[:, None] + obstacle.MARGIN).all()
    # every start-to-user segment crosses the open disc: every user is behind it
    seg = obstacle.segment_distance(s.start[:, None].expand_as(s.users), s.users, c[:, None])
    assert (seg < r[:, None]).all()
    # inside the 60-degree shadow cone: the angle to the centre direction is below asin(r / rho)
    cosang = (s.users * c[:, None]).sum(-1) / (torch.linalg.vector_norm(s.users, dim=-1) * obstacle.RHO)
    assert (cosang > math.cos(math.asin(obstacle.RADIUS / obstacle.RHO)) - 1e-6).all()
    assert (s.users.abs() <= 5.0).all() and ((s.demand >= 2) & (s.demand < 4)).all()
    one = obstacle.sample_scenarios(WORLD, 1, seed=0, first=7)
    assert torch.equal(one.users[0], s.users[7]) and torch.equal(one.centre[0], s.centre[7])
    assert torch.equal(s[3:5].centre, s.centre[3:5])
    with pytest.raises(ValueError, match="area_size"):
        obstacle.sample_scenarios(WORLD.replace(area_size=2.0), 1, seed=0)


def test_hard_indicator_catches_segments_that_cross_between_outside_endpoints():
    c, r = torch.tensor([[0.0, 0.0]]), torch.tensor([1.0])
    # both slot ends are outside the disc, the segment between them passes through it
    pos = torch.tensor([[[-1.5, 0.1], [1.5, 0.1], [1.5, 0.1]]])
    ends = torch.linalg.vector_norm(pos - c[:, None], dim=-1) - r
    assert (ends > 0).all()                                      # a slot-end check sees nothing
    clear = obstacle.clearance(pos, torch.tensor([2]), c, r)
    assert clear.item() == pytest.approx(0.1 - 1.0)
    # a segment that stays outside, tangent-near, is not a collision
    pos_ok = torch.tensor([[[-1.5, 1.05], [1.5, 1.05], [1.5, 1.05]]])
    assert obstacle.clearance(pos_ok, torch.tensor([2]), c, r).item() == pytest.approx(0.05)
    # only segments up to completion count: the crossing after completion is not executed
    late = torch.tensor([[[-1.5, 2.0], [-1.5, 0.1], [1.5, 0.1]]])
    assert obstacle.clearance(late, torch.tensor([1]), c, r).item() > 0
    assert obstacle.clearance(late, torch.tensor([2]), c, r).item() < 0


def test_collided_rollouts_are_failures_at_the_horizon():
    s = obstacle.sample_scenarios(WORLD, 4, seed=2)
    users = s.users
    # fly straight at user 0 (through the disc) and hover: cleared, but collided
    def straight(obs):
        q = obs[:, :2].unflatten(-1, (1, 2))
        w = users[:, :1]
        return {"heading": torch.atan2(w[..., 1] - q[..., 1], w[..., 0] - q[..., 0]),
                "speed": torch.clamp(torch.linalg.vector_norm(w - q, dim=-1), max=0.2)}
    world = WORLD.replace(num_users=1, horizon=200)
    one = obstacle.ObstacleScenarios(users[:, :1], s.demand[:, :1], s.start, s.centre, s.radius)
    q0 = F.starts(one, 1)
    roll, _ = F.closed_loop_rollout(straight, one, world, q0)
    m = fleet_mission_metrics(one, world, roll, q0, train_seconds=0.0, exec_seconds=0.0, updates=0)
    assert m.collided.all() and (m.min_clearance < 0).all()
    assert (m.completion_raw < world.horizon).all()              # it did clear the backlog ...
    assert (m.completion_slots == world.horizon).all() and not m.success.any()   # ... a failure all the same


def test_barrier_and_aware_observation():
    c, r = torch.tensor([[2.0, 0.0]]), torch.tensor([1.0])
    q = torch.tensor([[[2.0, 1.1], [2.0, 1.3], [2.0, 0.5]]])       # inside the buffer, outside, inside the disc
    pen = obstacle.barrier(q, c, r)
    assert torch.allclose(pen, torch.tensor([[0.1 ** 2, 0.0, 0.7 ** 2]]))
    assert torch.allclose(obstacle.barrier(q, c, r, hinge="linear"), torch.tensor([[0.1, 0.0, 0.7]]))
    obs = torch.tensor([[0.5, 0.5, 9.0, 9.0]])
    assert torch.equal(obstacle.observe(obs, c, r), torch.tensor([[0.5, 0.5, 9.0, 9.0, 1.5, -0.5, 1.0]]))
    with pytest.raises(ValueError, match="hinge"):
        obstacle.barrier(q, c, r, hinge="cubic")


def test_aware_policy_is_scored_by_the_hard_indicator():
    """The aware arm trains with the barrier and sees the disc, and its collisions are still
    counted by the hard indicator of every executed segment, as for the unaware arm."""
    world = WORLD.replace(num_users=2, horizon=100)
    s = obstacle.sample_scenarios(world, 3, seed=0)
    kw = dict(seed=0, max_updates=8, learn_allocation=True)
    aware = l4v_nofly.solve(s, world, aware=True, **kw)
    unaware = l4v_nofly.solve(s, world, **kw)
    for sol in (aware, unaware):
        m, pos = sol.metrics, sol.trajectories["positions"]
        T = torch.as_tensor(np.minimum(m.completion_raw.to_numpy(), world.horizon).copy())
        hard = obstacle.clearance(pos, T, s.centre, s.radius) < 0
        assert (m.collided.to_numpy() == hard.numpy()).all()
        assert (m.completion_slots[m.collided] == world.horizon).all()
        assert np.allclose(m.min_clearance, obstacle.clearance(pos, T, s.centre, s.radius).numpy())
    # the barrier is in the aware loss only: the same init, different training
    assert not torch.equal(aware.history["loss"], unaware.history["loss"])
    assert aware.policy.mlp.dims[0] == unaware.policy.mlp.dims[0] + 3
    with pytest.raises(ValueError, match="ObstacleScenarios"):
        l4v_nofly.solve(s[0:1].__class__.__bases__[0](s.users, s.demand, s.start), world, seed=0)
