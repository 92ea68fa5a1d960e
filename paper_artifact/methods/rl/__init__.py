"""What the reinforcement-learning baselines (``dqn``, ``a2c``, ``ddpg``; paper Sec. VI-B)
share, each algorithm reading top to bottom in its own file on top of it:

* ``config``: the reward and stopping rule the three share (``RewardStop``);
* ``env``: the mission MDP as a pure batched step (released reward, moves cut at the area
  boundary), several settings stacked into one batch, and ``InArea`` to execute a policy
  under the rule it was trained in;
* ``replay``: each agent's replay memory and its own counter-based random streams;
* ``loop``: the released stopping rule, the lockstep off-policy training loop with its
  learner interface (``OffPolicyLearner``) and the common scoring by ``mission_metrics``;
* ``checkpoint``: saving and resuming hours-long training runs.

The per-scenario optimiser (``RowAdam``) and the working-set helpers (``keep_rows``,
``store_rows``) live beside the other optimiser in ``nets``; the stacked per-row worlds
(``RowWorld``) in ``world``.
"""
