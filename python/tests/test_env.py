"""The panda_rl Python package against the Rust env and `runner train`."""

import math
import subprocess
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import panda_rl

TASKS = list(panda_rl.TASK_IDS)
# Known and accepted: the observation boxes are unbounded (as in gymnasium-robotics).
INFINITE_BOUND = "observation space m"


def bits(x):
    return np.asarray(x, dtype=np.float32).view(np.uint32)


@pytest.mark.parametrize("task", TASKS)
def test_env_checker_passes(task):
    # Through gymnasium.make, so that the checker also tries the other render modes.
    env = gym.make(panda_rl.TASK_IDS[task], max_steps=20, render_mode="rgb_array").unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    other = [str(w.message) for w in caught if INFINITE_BOUND not in str(w.message)]
    assert other == []


@pytest.mark.parametrize("task", TASKS)
def test_gymnasium_make_gives_the_task(task):
    env = gym.make(panda_rl.TASK_IDS[task], max_steps=7, eps=0.05)
    u = env.unwrapped
    assert isinstance(u, panda_rl.PandaGoalEnv)
    assert (u.task, u.max_steps, u.eps) == (task, 7, 0.05)
    obs, _ = env.reset(seed=3)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    assert env.observation_space.contains(obs)
    assert env.action_space.shape == (8,)


def splitmix(z):
    m = 2**64 - 1
    z = (z + 0x9E3779B97F4A7C15) & m
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & m
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & m
    return z ^ (z >> 31)


def test_reset_seeds_follow_the_train_stream():
    # Independent restatement of the run loop's derivation (rng.rs: derive_seed).
    def derive(seed, label, index):
        h = splitmix(seed)
        for b in label.encode():
            h = splitmix(h ^ b)
        return splitmix(h ^ splitmix(index))

    env = panda_rl.make("reach_target")
    _, info = env.reset(seed=11)
    seeds = [info["task_seed"]] + [env.reset()[1]["task_seed"] for _ in range(3)]
    assert seeds == [derive(11, "train-env", k) for k in range(1, 5)]
    assert panda_rl.derive_seed(2**64 - 1, "eval-env", 5) == derive(2**64 - 1, "eval-env", 5)
    # Seeding again restarts the stream; a task seed option bypasses it.
    assert env.reset(seed=11)[1]["task_seed"] == seeds[0]
    assert env.reset(options={"task_seed": 42})[1]["task_seed"] == 42
    # A seed at make() is the run seed of the first unseeded reset.
    assert panda_rl.make("reach_target", seed=11).reset()[1]["task_seed"] == seeds[0]


def run_train(runner, tmp_path, task, seed, episodes, max_steps):
    spec = tmp_path / f"{task}.yaml"
    spec.write_text(
        f"task: {task}\nalgorithm: random\nseed: {seed}\nepisodes: {episodes}\n"
        f"max_steps: {max_steps}\neval: {{every: {episodes}, episodes: 1}}\n"
        f"checkpoint_every: {episodes}\nsave_episodes: {{train_every: 1, eval: false}}\n"
    )
    out = tmp_path / task
    subprocess.run([str(runner), "train", str(spec), "--out", str(out), "--quiet"], check=True)
    saved = [e for e in panda_rl.saved_episodes(out / "episodes.bin") if e["kind"] == "train"]
    assert [e["episode"] for e in saved] == list(range(1, episodes + 1))
    return saved


@pytest.mark.parametrize("task", ["reach_target", "pick_and_lift"])
def test_same_seed_same_trajectory_as_runner_train(runner, tmp_path, task):
    saved = run_train(runner, tmp_path, task, seed=7, episodes=3, max_steps=12)
    env = panda_rl.make(task, max_steps=12, seed=7)
    for ep in saved:
        _, info = env.reset()
        assert info["task_seed"] == ep["seed"]
        for t, action in enumerate(ep["actions"]):
            obs, reward, terminated, truncated, _ = env.step(action)
            assert env.state_digest() == ep["digests"][t], f"episode {ep['episode']} step {t}"
            assert (bits(obs["achieved_goal"]) == bits(ep["achieved_goals"][t])).all()
            assert bits(reward) == bits(ep["rewards"][t])
        assert terminated or truncated
    # The comparison can fail: another run seed's first episode differs at its first step.
    other = panda_rl.make(task, max_steps=12, seed=8)
    other.reset()
    other.step(saved[0]["actions"][0])
    assert other.state_digest() != saved[0]["digests"][0]


def test_same_seed_same_observations_twice():
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(30, 8)).astype(np.float32)
    runs = []
    for _ in range(2):
        env = panda_rl.make("push_button", max_steps=30)
        obs, _ = env.reset(seed=5)
        trace = [obs]
        trace += [env.step(a)[0] for a in actions]
        runs.append(np.concatenate([np.concatenate(list(o.values())) for o in trace]))
    assert (bits(runs[0]) == bits(runs[1])).all()
    env = panda_rl.make("push_button")
    assert not np.array_equal(env.reset(seed=6)[0]["desired_goal"], runs[0][-4:])


def expect_error(kind, message, fn):
    with pytest.raises(kind) as e:
        fn()
    assert str(e.value) == message


def test_errors_are_python_exceptions_with_the_env_messages():
    names = ", ".join(panda_rl.task_names())
    expect_error(ValueError, f"unknown task 'nope' (valid tasks: {names})",
                 lambda: panda_rl.make("nope"))
    expect_error(ValueError, "eps must be > 0, got -1", lambda: panda_rl.make("open_drawer", eps=-1.0))
    expect_error(ValueError, "max_steps must be at least 1, got 0",
                 lambda: panda_rl.make("open_drawer", max_steps=0))
    expect_error(ValueError, "unknown gripper 'soft' (valid: continuous, discrete)",
                 lambda: panda_rl.make("open_drawer", gripper="soft"))
    env = panda_rl.make("reach_target")
    expect_error(RuntimeError, "step called before reset", lambda: env.step(np.zeros(8)))
    env.reset(seed=0)
    expect_error(ValueError, "action has 3 values, task reach_target expects 8",
                 lambda: env.step(np.zeros(3)))
    expect_error(ValueError, "action has shape (2, 4), task reach_target expects (8,)",
                 lambda: env.step(np.zeros((2, 4))))
    nan = np.zeros(8, np.float32)
    nan[2] = np.nan
    expect_error(ValueError, "action[2] is NaN: actions must be finite", lambda: env.step(nan))
    inf = np.zeros(8, np.float32)
    inf[7] = -np.inf
    expect_error(ValueError, "action[7] is -inf: actions must be finite", lambda: env.step(inf))
    expect_error(ValueError, "seed must be an integer in [0, 2^64), got -1",
                 lambda: panda_rl.make("reach_target", seed=-1))
    expect_error(ValueError, "unknown reset options ['seed'] (valid: task_seed)",
                 lambda: env.reset(options={"seed": 1}))
    expect_error(ValueError, "achieved_goal (2, 3) and desired_goal (2, 4) must have one shape "
                 "(..., 3) for task reach_target",
                 lambda: env.compute_reward(np.zeros((2, 3)), np.zeros((2, 4)), None))
    # The env still works after every error.
    assert env.step(np.zeros(8))[0]["observation"].shape == (22,)


def independent_success(achieved, desired, eps):
    # ||a - d|| <= eps with the squares summed in float64, dimension by dimension.
    a = np.asarray(achieved, np.float32).astype(np.float64)
    d = np.asarray(desired, np.float32).astype(np.float64)
    total = np.zeros(a.shape[:-1])
    for j in range(a.shape[-1]):
        total = total + (a[..., j] - d[..., j]) ** 2
    return np.where(np.sqrt(total) <= eps, 1.0, 0.0).astype(np.float32)


@pytest.mark.parametrize("task", TASKS)
def test_compute_reward_is_the_success_test_on_batches(task):
    env = panda_rl.make(task, max_steps=40)
    rng = np.random.default_rng(1)
    obs, _ = env.reset(seed=2)
    achieved, desired = [], []
    for _ in range(40):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 8))
        # The step's own reward is compute_reward of its goals, and the success flag.
        assert env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info) == reward
        assert info["is_success"] == (reward == 1.0) == terminated
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        if terminated or truncated:
            break
    ag = np.array(achieved, np.float32)
    n, dim = len(ag), ag.shape[1]
    # Desired goals at distances around eps in random directions, some exactly eps (in float32).
    direction = rng.normal(size=(n, dim))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    scale = rng.choice([0.5, 1.0, 1.0, 1.0 + 1e-7, 2.0], size=(n, 1)) * env.eps
    dg = (ag + direction * scale).astype(np.float32)
    rewards = env.compute_reward(ag, dg, None)
    assert rewards.shape == (n,) and rewards.dtype == np.float32
    assert (bits(rewards) == bits(independent_success(ag, dg, env.eps))).all()
    assert 0 < rewards.sum() < n
    # Any batch shape; HER's (batch, goal_dim) included.
    stacked = env.compute_reward(np.stack([ag, ag]), np.stack([dg, np.array(desired)]), None)
    assert stacked.shape == (2, n) and (stacked[0] == rewards).all()
    assert env.compute_reward(ag[0], ag[0], {}) == np.float32(1.0)


def test_truncated_at_the_step_limit_and_terminated_on_success():
    env = panda_rl.make("reach_target", max_steps=5, eps=1e-6)
    env.reset(seed=0)
    flags = [env.step(np.zeros(8))[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]
    env = panda_rl.make("reach_target", max_steps=5, eps=10.0)
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(np.zeros(8))
    assert (reward, terminated, truncated, info["is_success"]) == (1.0, True, False, True)


def test_minus_one_zero_rewards_and_success_that_does_not_end_the_episode():
    # gymnasium-robotics' convention: 0 on success, -1 otherwise, episodes end by time only.
    env = panda_rl.make("reach_target", max_steps=3, eps=10.0, reward="minus_one_zero",
                        success_ends_episode=False)
    env.reset(seed=0)
    steps = [env.step(np.zeros(8)) for _ in range(3)]
    assert [(r, te, tr, i["is_success"]) for _, r, te, tr, i in steps] == [
        (0.0, False, False, True), (0.0, False, False, True), (0.0, False, True, True)]
    obs = steps[0][0]
    assert env.compute_reward(obs["achieved_goal"], obs["desired_goal"], None) == 0.0
    env = panda_rl.make("reach_target", max_steps=3, eps=1e-6, reward="minus_one_zero")
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(np.zeros(8))
    assert (reward, terminated, truncated, info["is_success"]) == (-1.0, False, False, False)
    with pytest.raises(ValueError, match="unknown reward 'negative' \\(valid: zero_one, "
                                         "minus_one_zero\\)"):
        panda_rl.make("reach_target", reward="negative")
    with pytest.raises(ValueError, match="success_ends_episode must be True or False"):
        panda_rl.make("reach_target", success_ends_episode="no")


def test_gripper_modes_read_the_last_action_dimension():
    finger = {}
    for mode in ["continuous", "discrete"]:
        env = panda_rl.make("reach_target", gripper=mode)
        env.reset(seed=0)
        a = np.zeros(8, np.float32)
        a[7] = -0.2  # continuous: fingers at 0.016 m; discrete: below 0.5, so closed
        for _ in range(20):
            obs = env.step(a)[0]
        finger[mode] = obs["observation"][14]
    assert abs(finger["continuous"] - 0.016) < 0.002
    assert finger["discrete"] < 0.005


def test_render_gives_rgb_frames_of_the_state():
    env = panda_rl.make("reach_target", render_mode="rgb_array")
    assert "task" in env.cameras() and env.camera == "task"
    env.reset(seed=0)
    first = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    assert first.std() > 0
    assert np.array_equal(env.render(), first)
    env.reset(seed=1)  # another target position
    assert not np.array_equal(env.render(), first)
    env.camera = "no_such_camera"
    with pytest.raises(RuntimeError, match="no_such_camera"):
        env.render()
    with pytest.warns(UserWarning, match="render_mode"):
        assert panda_rl.make("reach_target").render() is None
