"""The panda-rl Franka Panda tasks as gymnasium goal environments.

    import panda_rl
    env = panda_rl.make("reach_target", max_steps=50, eps=0.05, seed=0)

or, after ``import panda_rl``, ``gymnasium.make("panda_rl/ReachTarget-v0")``.
"""

from panda_rl._core import derive_seed, read_saved_episodes, task_names
from panda_rl.env import TASK_IDS, PandaGoalEnv, make, register_envs

__all__ = [
    "PandaGoalEnv",
    "TASK_IDS",
    "derive_seed",
    "make",
    "read_saved_episodes",
    "register_envs",
    "saved_episodes",
    "task_names",
]


def saved_episodes(path):
    """The episodes a run saved (``<run>/episodes.bin``) with numpy arrays: ``actions``
    (steps x action_dim), ``rewards`` (steps), ``achieved_goals`` (steps x goal_dim),
    ``digests`` (the simulator state's digest after each step), ``seed`` (the task seed)."""
    import numpy as np

    out = []
    for ep in read_saved_episodes(str(path)):
        ep = dict(ep)
        ep["actions"] = np.frombuffer(ep["actions"], np.float32).reshape(-1, ep["action_dim"])
        ep["rewards"] = np.frombuffer(ep["rewards"], np.float32)
        ep["achieved_goals"] = np.frombuffer(ep["achieved_goals"], np.float32).reshape(
            -1, ep["goal_dim"]
        )
        out.append(ep)
    return out


register_envs()
