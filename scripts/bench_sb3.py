"""Gradient steps per second of stable-baselines3's TD3.train() and SAC.train() on a filled
replay buffer, at the sizes `runner bench agent td3|sac` uses: batch 256, SB3's default
net_arch (TD3 [400, 300], SAC [256, 256]), 2 critics, the task's input (observation ++ goal)
and action sizes (push_button: 23 + 4 and 8), one torch thread and one BLAS thread.

Run by scripts/bench_sb3.sh (which makes the virtualenv); prints one line per learner and,
with --json, writes the figures there.

Two figures per learner, both from this thread's CPU time (time.thread_time, as our bench
uses the thread's schedstat): train() as SB3 runs it (replay sampling included) and train()
minus the replay sampling timed alone (what our bench times: its batches are made beforehand).
The second is the faster SB3 figure and the one our bench's ratio uses. Third: the matrix
products one of our gradient steps needs at least, timed alone in this torch (the floor a
step can reach with this BLAS), and its rate as a multiple of SB3's.
"""

import argparse
import json
import os
import platform
import sys
import time

if os.environ.get("OPENBLAS_NUM_THREADS") != "1" or os.environ.get("OMP_NUM_THREADS") != "1":
    # BLAS reads its thread count when the library loads: set it before torch is imported.
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    os.environ["OMP_NUM_THREADS"] = "1"
    os.execv(sys.executable, [sys.executable] + sys.argv)

import gymnasium as gym
import numpy as np
import torch
import stable_baselines3 as sb3
from stable_baselines3 import SAC, TD3

# obs ++ goal and action sizes of the tasks (`runner tasks`).
TASKS = {
    "reach_target": (22 + 3, 8),
    "push_button": (23 + 4, 8),
}


class FlatEnv(gym.Env):
    """Only the spaces matter: train() never steps the env."""

    def __init__(self, inputs, actions):
        self.observation_space = gym.spaces.Box(-10.0, 10.0, (inputs,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (actions,), np.float32)

    def reset(self, seed=None, options=None):
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):
        return self.reset()[0], 0.0, False, False, {}


def fill(model, rng, size):
    """Uniform observations and actions, rewards 0/1 with p 0.1, dones with p 0.05 (as our
    bench's batches)."""
    buf = model.replay_buffer
    inputs = model.observation_space.shape[0]
    actions = model.action_space.shape[0]
    buf.observations[:size] = rng.uniform(-1, 1, (size, 1, inputs))
    buf.next_observations[:size] = rng.uniform(-1, 1, (size, 1, inputs))
    buf.actions[:size] = rng.uniform(-1, 1, (size, 1, actions))
    buf.rewards[:size] = (rng.random((size, 1)) < 0.1).astype(np.float32)
    buf.dones[:size] = (rng.random((size, 1)) < 0.05).astype(np.float32)
    buf.pos = 0
    buf.full = True


def cpu_time_of(fn, seconds, min_runs):
    """(runs, wall seconds per run, CPU seconds per run) of fn() repeated for >= seconds."""
    runs, wall0, cpu0 = 0, time.perf_counter(), time.thread_time()
    while runs < min_runs or time.perf_counter() - wall0 < seconds:
        fn()
        runs += 1
    return runs, (time.perf_counter() - wall0) / runs, (time.thread_time() - cpu0) / runs


def layer_products(name, inputs, actions, net_arch, batch):
    """The matrix products one gradient step of ours needs at least (forward addmm, weight
    and input gradients; no critic weight gradients in the actor loss), as closures: their
    time is the step's floor with this BLAS. TD3's actor step counts half (policy_delay 2)."""
    def sizes(i, o):
        return list(zip([i] + net_arch, net_arch + [o]))
    actor = sizes(inputs, actions if name == "td3" else 2 * actions)
    critic = sizes(inputs + actions, 1)
    ops = []
    def fwd(layers):
        for i, o in layers:
            x, w, b = torch.randn(batch, i), torch.randn(o, i), torch.randn(o)
            ops.append(lambda x=x, w=w, b=b: torch.addmm(b, x, w.t()))
    def weight_grads(layers):
        for i, o in layers:
            d, h = torch.randn(batch, o), torch.randn(batch, i)
            ops.append(lambda d=d, h=h: d.t().mm(h))
    def input_grads(layers, first):
        for k, (i, o) in enumerate(layers):
            if k or first:
                d, w = torch.randn(batch, o), torch.randn(o, i)
                ops.append(lambda d=d, w=w: d.mm(w))
    n = 2  # critics
    # Critic step: target actor, target critics, critics forward; critics backward.
    fwd(actor)
    for _ in range(2 * n):
        fwd(critic)
    for _ in range(n):
        weight_grads(critic)
        input_grads(critic, False)
    critic_step = list(ops)
    ops.clear()
    # Actor step: actor forward (SAC: also on s'), critic(s) at pi forward and input gradient,
    # actor backward.
    fwd(actor)
    for _ in range(1 if name == "td3" else n):
        fwd(critic)
        input_grads(critic, True)
    weight_grads(actor)
    input_grads(actor, False)
    if name == "sac":
        fwd(actor)
    actor_step = list(ops)
    return critic_step, actor_step, 0.5 if name == "td3" else 1.0


def bench(name, task, seconds, batch, buffer_size, seed):
    inputs, actions = TASKS[task]
    env = FlatEnv(inputs, actions)
    cls = {"td3": TD3, "sac": SAC}[name]
    net_arch = {"td3": [400, 300], "sac": [256, 256]}[name]
    model = cls(
        "MlpPolicy",
        env,
        buffer_size=buffer_size,
        batch_size=batch,
        learning_starts=0,
        policy_kwargs={"net_arch": net_arch},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    model._setup_learn(total_timesteps=1)  # the logger train() writes to
    fill(model, np.random.default_rng(seed), buffer_size)
    # Whole actor-delay cycles (TD3's policy_delay 2): steps per call even.
    steps = 8
    model.train(gradient_steps=steps, batch_size=batch)  # warm-up
    runs, wall, cpu = cpu_time_of(
        lambda: model.train(gradient_steps=steps, batch_size=batch), seconds, 3
    )
    s_runs, s_wall, s_cpu = cpu_time_of(
        lambda: model.replay_buffer.sample(batch, env=model._vec_normalize_env), seconds / 4, 20
    )
    critic_step, actor_step, actor_share = layer_products(
        name, inputs, actions, net_arch, batch
    )
    run_all = lambda ops: [op() for op in ops]
    _, _, c_cpu = cpu_time_of(lambda: run_all(critic_step), seconds / 4, 20)
    _, _, a_cpu = cpu_time_of(lambda: run_all(actor_step), seconds / 4, 20)
    floor_cpu = c_cpu + actor_share * a_cpu
    step_cpu, step_wall = cpu / steps, wall / steps
    net_cpu = step_cpu - s_cpu
    params = sum(p.numel() for p in model.policy.actor.parameters()) + sum(
        p.numel() for p in model.policy.critic.parameters()
    )
    return {
        "learner": name,
        "task": task,
        "batch": batch,
        "net_arch": net_arch,
        "parameters": params,
        "gradient_steps_timed": runs * steps,
        "train_step_wall_ms": 1e3 * step_wall,
        "train_step_cpu_ms": 1e3 * step_cpu,
        "train_steps_per_second": 1.0 / step_cpu,
        "sample_cpu_ms": 1e3 * s_cpu,
        "step_without_sampling_cpu_ms": 1e3 * net_cpu,
        "steps_per_second": 1.0 / net_cpu,
        "layer_products_cpu_ms": 1e3 * floor_cpu,
    }


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("learners", nargs="*", help="td3, sac (default both)")
    p.add_argument("--task", default="push_button", choices=sorted(TASKS))
    p.add_argument("--seconds", type=float, default=3.0, help="minimum seconds per figure")
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--buffer-size", type=int, default=20000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", help="write the figures to this file")
    a = p.parse_args()
    a.learners = a.learners or ["td3", "sac"]
    for name in a.learners:
        if name not in ("td3", "sac"):
            p.error(f"unknown learner '{name}'; known: td3, sac")
    if not (a.seconds > 0):
        p.error(f"--seconds must be positive, got {a.seconds}")
    torch.set_num_threads(1)
    info = {
        "sb3": sb3.__version__,
        "torch": torch.__version__,
        "python": platform.python_version(),
        "torch_threads": torch.get_num_threads(),
        "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        "results": [],
    }
    print(
        f"stable-baselines3 {info['sb3']}, torch {info['torch']}, torch threads "
        f"{info['torch_threads']}, OPENBLAS_NUM_THREADS {info['openblas_threads']}"
    )
    for name in a.learners:
        r = bench(name, a.task, a.seconds, a.batch, a.buffer_size, a.seed)
        info["results"].append(r)
        print(
            f"sb3 {name} ({a.task}, batch {a.batch}, net_arch {r['net_arch']}, "
            f"{r['parameters']} parameters): train() {r['train_step_wall_ms']:.3f} ms wall, "
            f"{r['train_step_cpu_ms']:.3f} ms CPU per gradient step "
            f"({r['gradient_steps_timed']} steps), {r['train_steps_per_second']:.1f}/s; replay "
            f"sample {r['sample_cpu_ms']:.3f} ms CPU; without it {r['steps_per_second']:.1f} "
            f"gradient steps/s; the layer products of one step of ours alone "
            f"{r['layer_products_cpu_ms']:.3f} ms CPU ({1e3 / r['layer_products_cpu_ms']:.1f}/s, "
            f"{1e3 / r['layer_products_cpu_ms'] / r['steps_per_second']:.2f}x SB3)",
            flush=True,
        )
    if a.json:
        tmp = a.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump(info, f, indent=1)
        os.replace(tmp, a.json)


if __name__ == "__main__":
    main()
