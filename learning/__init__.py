"""The offline learning side (needs the ``[learning]`` extra): the walking-primitive generators
learned from the optimized library, and residual policies over the planner trained with
stable-baselines3: :mod:`learning.hyperparams` (``configs/rl/``), :mod:`learning.training`,
:mod:`learning.policy` (a saved policy and the env it was trained on), :mod:`learning.rollouts`
(episodes and their summary) and :mod:`learning.curves`."""
