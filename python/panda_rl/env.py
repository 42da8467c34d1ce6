"""The gymnasium side: `PandaGoalEnv` wraps the Rust env (`panda_rl._core.RawEnv`)."""

import numpy as np
import gymnasium as gym
from gymnasium import spaces

from panda_rl import _core

# gymnasium ids of the five study tasks (point_reach, the debug task, is reachable via make()).
TASK_IDS = {
    "reach_target": "panda_rl/ReachTarget-v0",
    "push_button": "panda_rl/PushButton-v0",
    "toilet_seat_down": "panda_rl/ToiletSeatDown-v0",
    "open_drawer": "panda_rl/OpenDrawer-v0",
    "pick_and_lift": "panda_rl/PickAndLift-v0",
}

# The label `runner train` derives its training episodes' task seeds with.
TRAIN_STREAM = "train-env"


def _f32(b):
    return np.frombuffer(b, dtype=np.float32).copy()


class PandaGoalEnv(gym.Env):
    """A panda-rl task with gymnasium-robotics' goal-env conventions.

    Observations are dicts of float32 ``observation``, ``achieved_goal`` and ``desired_goal``.
    The reward is sparse, 1 on success and 0 otherwise (panda-rl's convention, not
    gymnasium-robotics' -1/0; ``reward="minus_one_zero"`` gives 0 and -1); ``terminated`` on
    success (unless ``success_ends_episode=False``: then episodes run to ``max_steps``, as
    gymnasium-robotics' Fetch tasks), ``truncated`` at ``max_steps``.
    Actions are in [-1, 1]^8 (7 joint-velocity dims and the gripper, ``a[7]``, read as
    ``(a[7] + 1) / 2``, continuous or discrete per ``gripper``); values outside are clipped,
    NaN or inf is a ValueError.

    Seeding follows ``runner train``: ``reset(seed=s)`` starts run seed ``s``, and the k-th
    reset since then (k = 1, 2, ...) uses the task seed ``derive_seed(s, "train-env", k)``,
    which is the one training episode k of a run with seed ``s`` uses. ``reset(options=
    {"task_seed": t})`` resets with task seed ``t`` itself (e.g. a saved episode's seed).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        task="reach_target",
        max_steps=200,
        eps=None,
        seed=None,
        gripper="continuous",
        render_mode=None,
        camera=None,
        reward="zero_one",
        success_ends_episode=True,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r} is not supported (valid: None, 'rgb_array')"
            )
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)):
            raise ValueError(f"max_steps must be an integer, got {max_steps!r}")
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps}")
        if not isinstance(success_ends_episode, (bool, np.bool_)):
            raise ValueError(
                f"success_ends_episode must be True or False, got {success_ends_episode!r}"
            )
        self._raw = _core.RawEnv(
            str(task), int(max_steps), eps, str(gripper), str(reward), bool(success_ends_episode)
        )
        self.reward, self.success_ends_episode = str(reward), bool(success_ends_episode)
        name, obs_dim, goal_dim, action_dim, eps_used, dt, _ = self._raw.info()
        self.task, self.max_steps, self.eps, self.gripper = name, int(max_steps), eps_used, gripper
        self.goal_dim = goal_dim
        self.render_mode = render_mode
        self.camera = camera if camera is not None else self._raw.default_camera()
        self.metadata = dict(self.metadata, render_fps=round(1.0 / dt))
        box = lambda n: spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)  # noqa: E731
        self.observation_space = spaces.Dict(
            {
                "observation": box(obs_dim),
                "achieved_goal": box(goal_dim),
                "desired_goal": box(goal_dim),
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(action_dim,), dtype=np.float32)
        self._run_seed = None if seed is None else self._check_seed(seed)
        self._episode = 0

    @staticmethod
    def _check_seed(seed):
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not (
            0 <= int(seed) < 2**64
        ):
            raise ValueError(f"seed must be an integer in [0, 2^64), got {seed!r}")
        return int(seed)

    def _obs(self, o, ag, dg):
        return {"observation": _f32(o), "achieved_goal": _f32(ag), "desired_goal": _f32(dg)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self._run_seed, self._episode = self._check_seed(seed), 0
        elif self._run_seed is None:
            # Never seeded: a run seed from gymnasium's generator (itself from OS entropy).
            self._run_seed = int(self.np_random.integers(0, 2**63))
        options = options or {}
        unknown = set(options) - {"task_seed"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)} (valid: task_seed)")
        if "task_seed" in options:
            task_seed = self._check_seed(options["task_seed"])
        else:
            self._episode += 1
            task_seed = _core.derive_seed(self._run_seed, TRAIN_STREAM, self._episode)
        obs = self._obs(*self._raw.reset(task_seed))
        info = {"is_success": False, "task_seed": task_seed}
        return obs, info

    def step(self, action):
        a = np.asarray(action, dtype=np.float32)
        if a.ndim != 1:
            # A flat action of the wrong length gets the Rust env's own message.
            raise ValueError(
                f"action has shape {a.shape}, task {self.task} expects {self.action_space.shape}"
            )
        o, ag, dg, reward, success, terminated, truncated = self._raw.step(a.tobytes())
        return (
            self._obs(o, ag, dg),
            float(reward),
            bool(terminated),
            bool(truncated),
            {"is_success": bool(success)},
        )

    def compute_reward(self, achieved_goal, desired_goal, info=None):
        """The env's reward (exactly its success test, ||achieved - desired|| <= eps accumulated
        in float64 over float32 goals) for goals of shape (..., goal_dim); returns float32
        rewards of shape (...)."""
        a = np.asarray(achieved_goal, dtype=np.float32)
        d = np.asarray(desired_goal, dtype=np.float32)
        if a.shape != d.shape or a.ndim == 0 or a.shape[-1] != self.goal_dim:
            raise ValueError(
                f"achieved_goal {a.shape} and desired_goal {d.shape} must have one shape "
                f"(..., {self.goal_dim}) for task {self.task}"
            )
        a, d = np.ascontiguousarray(a), np.ascontiguousarray(d)
        r = np.frombuffer(self._raw.compute_reward(a.tobytes(), d.tobytes()), np.float32)
        r = r.reshape(a.shape[:-1]).copy()
        return r if r.ndim else np.float32(r)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "render() without a render_mode: make the env with render_mode='rgb_array'"
            )
            return None
        height, width, rgb = self._raw.render(self.camera)
        return np.frombuffer(rgb, dtype=np.uint8).reshape(height, width, 3).copy()

    def state_digest(self):
        """Digest of the full simulator state (what ``runner`` saves after each step)."""
        return self._raw.state_digest()

    def cameras(self):
        return self._raw.cameras()


def make(task, max_steps=200, eps=None, seed=None, **kwargs):
    """A `PandaGoalEnv` for `task` (a panda-rl task name, see `panda_rl.task_names()`)."""
    return PandaGoalEnv(task, max_steps=max_steps, eps=eps, seed=seed, **kwargs)


def register_envs():
    """Registers the five study tasks with gymnasium (done on ``import panda_rl``)."""
    for task, env_id in TASK_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=PandaGoalEnv, kwargs={"task": task})
