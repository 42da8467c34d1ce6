"""stable-baselines3's TD3+HER and SAC+HER on panda_rl's reach_target at a sweep file's settings,
side by side with our TD3+HER and SAC+HER from the same sweep (its `runner report`).

Run by scripts/compare_sb3.sh (which makes the virtualenv and runs our sweep first).
"""

import argparse
import csv
import json
import math
import os
import pathlib
import platform
import subprocess
import sys
import time

import numpy as np
import torch
import yaml
import stable_baselines3 as sb3
from stable_baselines3 import SAC, TD3, HerReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import panda_rl

# Student's t 0.975 quantiles for 1..10 degrees of freedom (as src/experiment/stats.rs).
T975 = [12.7062, 4.3027, 3.1824, 2.7764, 2.5706, 2.4469, 2.3646, 2.3060, 2.2622, 2.2281]


def mean_ci(xs):
    n = len(xs)
    mean = sum(xs) / n
    if n < 2:
        return mean, float("nan"), float("nan")
    half = T975[n - 2] * math.sqrt(sum((x - mean) ** 2 for x in xs) / (n - 1) / n)
    return mean, mean - half, mean + half


def rolling(xs, window):
    return [sum(xs[max(0, i + 1 - window) : i + 1]) / len(xs[max(0, i + 1 - window) : i + 1])
            for i in range(len(xs))]


def summarise(runs, threshold, window):
    """runs: [(evals [(episode, success)], env_steps, wall_seconds)] -> the report's numbers."""
    finals, reach, reached, sps = [], [], 0, []
    for evals, steps, wall in runs:
        rates = [s for _, s in evals]
        tail = rates[-window:]
        finals.append(sum(tail) / len(tail))
        smooth = rolling(rates, window)
        hit = next((evals[i][0] for i, s in enumerate(smooth) if s >= threshold), None)
        reached += hit is not None
        reach.append(hit if hit is not None else evals[-1][0])
        sps.append(steps / wall)
    return {
        "seeds": len(runs),
        "final": mean_ci(finals),
        "to_threshold": mean_ci(reach),
        "reached": reached,
        "steps_per_second": sum(sps) / len(sps),
    }


def read_ours(run_dir):
    with open(run_dir / "eval.csv") as f:
        evals = [(int(r["episode"]), float(r["success_rate"])) for r in csv.DictReader(f)]
    with open(run_dir / "train.csv") as f:
        last = list(csv.DictReader(f))[-1]
    return evals, int(last["env_steps"]), float(last["wall_seconds"])


def check_against_report(summary, report_csv, task, variant):
    """Our runs summarised here must give `runner report`'s numbers (the same method)."""
    with open(report_csv) as f:
        row = next(r for r in csv.DictReader(f) if (r["task"], r["variant"]) == (task, variant))
    pairs = [
        (summary["final"][0], float(row["final_success"])),
        (summary["to_threshold"][0], float(row["episodes_to_threshold"])),
        (summary["reached"], int(row["seeds_reached"])),
    ]
    if any(abs(a - b) > 1e-9 for a, b in pairs):
        raise SystemExit(f"{variant}: this script's summary {pairs} differs from {report_csv}")


class EpisodeEval(BaseCallback):
    """Counts training episodes; after every `every`-th, `k` greedy episodes on the seeds our run
    loop uses (derive_seed(seed, "eval-env", round * k + i)); stops after `episodes`."""

    def __init__(self, make_env, seed, episodes, every, k):
        super().__init__()
        self.make_env, self.seed, self.episodes, self.every, self.k = make_env, seed, episodes, every, k
        self.eval_env = make_env(seed)
        self.done_episodes = 0
        self.evals = []
        self.eval_seconds = 0.0

    def evaluate(self):
        started = time.perf_counter()
        vec = self.training_env
        rnd = self.done_episodes // self.every
        successes = 0
        for i in range(self.k):
            task_seed = panda_rl.derive_seed(self.seed, "eval-env", rnd * self.k + i)
            obs, _ = self.eval_env.reset(options={"task_seed": task_seed})
            while True:
                batch = {key: v[None] for key, v in obs.items()}
                action, _ = self.model.predict(vec.normalize_obs(batch), deterministic=True)
                obs, _, terminated, truncated, info = self.eval_env.step(action[0])
                if terminated or truncated:
                    successes += info["is_success"]
                    break
        self.evals.append((self.done_episodes, successes / self.k))
        self.eval_seconds += time.perf_counter() - started
        print(f"  seed {self.seed}: episode {self.done_episodes}/{self.episodes}, "
              f"{self.num_timesteps} steps, success {successes / self.k:.1f}", flush=True)

    def _on_step(self):
        for done in self.locals["dones"]:
            if done:
                self.done_episodes += 1
                if self.done_episodes % self.every == 0:
                    self.evaluate()
        return self.done_episodes < self.episodes


def train_sb3(algo, variant, cfg, seed):
    hp = variant["hyperparameters"]
    her = hp["buffer"]["her"]
    make_env = lambda s: panda_rl.make(  # noqa: E731
        cfg["tasks"][0], max_steps=cfg["max_steps"], eps=cfg["eps"], seed=s
    )
    env = DummyVecEnv([lambda: make_env(seed)])
    if hp.get("normalize", {}).get("enabled", False):
        env = VecNormalize(env, norm_obs=True, norm_reward=False, clip_obs=10.0, gamma=hp["gamma"])
    else:
        env = VecNormalize(env, norm_obs=False, norm_reward=False)
    common = dict(
        buffer_size=hp["buffer"]["capacity"],
        learning_starts=hp["learning_starts"],
        batch_size=hp.get("batch_size", 256),
        tau=hp["tau"],
        gamma=hp["gamma"],
        train_freq=1,
        gradient_steps=1,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=her["k"], goal_selection_strategy=her["strategy"]),
        policy_kwargs=dict(net_arch=hp["net_arch"]),
        seed=seed,
        device="cpu",
        verbose=0,
    )
    action_dim = env.action_space.shape[0]
    if algo == "td3":
        model = TD3(
            "MultiInputPolicy", env, learning_rate=hp.get("lr", 1e-3),
            action_noise=NormalActionNoise(np.zeros(action_dim), 0.1 * np.ones(action_dim)),
            policy_delay=2, target_policy_noise=0.2, target_noise_clip=0.5, **common,
        )
    else:
        model = SAC(
            "MultiInputPolicy", env, learning_rate=hp.get("lr", 3e-4),
            ent_coef=f"auto_{hp.get('ent_coef_init', 1.0)}", target_entropy="auto", **common,
        )
    callback = EpisodeEval(make_env, seed, cfg["episodes"], cfg["eval"]["every"],
                           cfg["eval"]["episodes"])
    started = time.perf_counter()
    # An upper bound: the callback stops at the episode budget.
    model.learn(total_timesteps=cfg["episodes"] * cfg["max_steps"], callback=callback)
    wall = time.perf_counter() - started
    return callback.evals, int(model.num_timesteps), wall


def sb3_run(algo, name, cfg, seed, out):
    """One SB3 run's (evals, steps, wall seconds), trained once: kept in out/sb3/NAME/seedS.json
    (written to a temp file, then renamed), so that a rerun resumes with the missing runs."""
    path = out / "sb3" / name / f"seed{seed}.json"
    if path.exists():
        r = json.loads(path.read_text())
        return [tuple(e) for e in r["evals"]], r["env_steps"], r["wall_seconds"]
    evals, steps, wall = train_sb3(algo, cfg["variants"][name], cfg, seed)
    print(f"sb3 {name} seed {seed}: {steps} steps in {wall:.1f} s, last evals "
          f"{[r for _, r in evals[-5:]]}", flush=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"evals": evals, "env_steps": steps, "wall_seconds": wall}))
    os.replace(tmp, path)
    return evals, steps, wall


def fmt(ci, digits):
    mean, lo, hi = ci
    if math.isnan(lo):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def clip(ci, lo, hi):
    if math.isnan(ci[1]):
        return ci
    return ci[0], max(lo, ci[1]), min(hi, ci[2])


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--config", default="configs/quickstart.yaml")
    ap.add_argument("--ours", required=True, help="our sweep folder (runner sweep --out)")
    ap.add_argument("--out", required=True, help="folder for comparison.md and the SB3 runs")
    ap.add_argument("--only", metavar="VARIANT:SEED", help="train just this SB3 run (td3_her:0)")
    args = ap.parse_args()
    cfg = yaml.safe_load(open(args.config))
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)  # as our runs (LibTorch intra-op threads 1)
    seeds = list(range(cfg["seeds"])) if isinstance(cfg["seeds"], int) else cfg["seeds"]
    threshold, window = cfg["report"]["threshold"], cfg["report"]["window"]
    task = cfg["tasks"][0]
    algos = {"td3_her": "td3", "sac_her": "sac"}
    if args.only:
        name, seed = args.only.split(":")
        sb3_run(algos[name], name, cfg, int(seed), out)
        return 0
    rows = []
    for name, algo in algos.items():
        ours = [read_ours(pathlib.Path(args.ours) / task / name / f"seed{s}") for s in seeds]
        theirs = [sb3_run(algo, name, cfg, s, out) for s in seeds]
        mine = summarise(ours, threshold, window)
        check_against_report(mine, pathlib.Path(args.ours) / "report/summary.csv", task, name)
        rows.append((name, "panda-rl", mine))
        rows.append((name, f"SB3 {sb3.__version__}", summarise(theirs, threshold, window)))
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    lines = [
        f"{task}, {args.config}: {cfg['episodes']} episodes of at most {cfg['max_steps']} steps, "
        f"eps {cfg['eps']}, {len(seeds)} seeds; {time.strftime('%Y-%m-%d')}, commit {commit}, "
        f"Python {platform.python_version()}, torch {torch.__version__}, 1 thread",
        "",
        f"| variant | implementation | final success | episodes to {threshold} | reached | steps/s |",
        "|---|---|---|---|---|---|",
    ]
    for name, impl, s in rows:
        lines.append(
            f"| {name} | {impl} | {fmt(clip(s['final'], 0, 1), 2)} | "
            f"{'' if s['reached'] == s['seeds'] else '>= '}"  # some seeds count at their end
            f"{fmt(clip(s['to_threshold'], 0, cfg['episodes']), 0)} | "
            f"{s['reached']}/{s['seeds']} | {s['steps_per_second']:.0f} |"
        )
    (out / "comparison.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
