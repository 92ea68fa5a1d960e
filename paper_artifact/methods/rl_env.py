"""Compatibility: the names of the former ``rl_env`` module, which now live in ``methods.rl``
(``env``, ``replay``, ``loop``, ``checkpoint``), ``nets`` (``RowAdam``, ``keep_rows``,
``store_rows``), ``world`` (``RowWorld``) and ``methods.spec`` (``validate_config``).
New code imports them from there."""
from ..nets import RowAdam, keep_rows, store_rows  # noqa: F401
from ..world import RowWorld  # noqa: F401
from .a2c import discounted_returns  # noqa: F401
from .rl.checkpoint import Checkpoint  # noqa: F401
from .rl.env import InArea, project_into_area, stack_settings  # noqa: F401
from .rl.loop import FLUSH_DENORMALS, FLUSH_EXACT_ABOVE, StopRule, Training, make_rule, score, train_off_policy  # noqa: F401
from .rl.replay import ReplayBuffer, ScenarioStreams  # noqa: F401
from .spec import validate_config  # noqa: F401
