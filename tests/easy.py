"""Easy instances shared by the method tests: two users in a 4 x 4 area, hand-placed far
enough apart that hovering at the start is slow, so "beats hovering" is a real check."""
from paper_artifact.world import Scenarios, WorldConfig

EASY = WorldConfig(num_users=2, area_size=4.0)
EASY_SCENARIOS = Scenarios.from_arrays([[[1.9, 1.8], [1.2, -1.9]], [[-1.9, -1.5], [-1.8, 1.7]],
                                        [[1.9, 0.2], [1.5, 1.9]], [[-1.8, 1.9], [-0.5, 1.9]]],
                                       [[2.5, 3.0], [2.0, 3.5], [3.0, 2.2], [2.8, 2.6]])
